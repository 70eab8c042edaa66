"""ROS domain ids for harnesses that must not hear each other.

Each in-process loop (:class:`sim_nodes.demo_flight.LoopHarness`) runs on a ROS domain of
its own so that runs side by side on one machine (two test runs, a test run and the demo,
the workers of one ``pytest -n N`` run) do not exchange messages.

* :data:`USABLE_DOMAIN_IDS`: the ids whose Fast DDS default ports (7400 + 250·id + …)
  stay outside Linux's ephemeral port range 32768–60999: 0–101 and 215–232. Id 0 (the ROS
  default) is left out.
* The environment variable ``LPV_ROS_DOMAIN_IDS`` (e.g. ``"1-50,215-223"``) narrows the ids
  this process and its children choose from; the test suite gives every pytest-xdist worker
  a disjoint share (:func:`worker_share`, tests/conftest.py).
* :func:`default_domain_id` picks one of them from the pid and an offset.
"""

from __future__ import annotations

import os

from lpv_design.errors import LPVError

__all__ = ["USABLE_DOMAIN_IDS", "ENV", "domain_ids", "default_domain_id", "worker_share",
           "format_ids"]

#: ROS domain ids with Fast DDS default ports outside the ephemeral range (0 left out)
USABLE_DOMAIN_IDS = tuple(range(1, 102)) + tuple(range(215, 233))
#: the environment variable that narrows the ids (comma-separated ids or ``a-b`` ranges)
ENV = "LPV_ROS_DOMAIN_IDS"


def domain_ids(environ=None):
    """The domain ids this process may use: ``LPV_ROS_DOMAIN_IDS`` if set, else all usable.

    Parameters
    ----------
    environ : mapping, optional
        Default ``os.environ``.

    Returns
    -------
    tuple of int

    Raises
    ------
    LPVError
        A malformed value or an id outside :data:`USABLE_DOMAIN_IDS` (named).
    """
    text = (os.environ if environ is None else environ).get(ENV, "").strip()
    if not text:
        return USABLE_DOMAIN_IDS
    ids = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise LPVError(f"{ENV}={text!r}: {part.strip()!r} is not an id or an a-b range")
        ids.extend(range(a, b + 1))
    bad = sorted(set(ids) - set(USABLE_DOMAIN_IDS))
    if bad or not ids:
        raise LPVError(f"{ENV}={text!r}: ids must lie in 1-101 or 215-232 (bad: {bad or 'none given'})")
    return tuple(dict.fromkeys(ids))


def default_domain_id(offset=0, environ=None):
    """A domain id of :func:`domain_ids` derived from the pid, so parallel runs do not collide;
    ``offset`` separates harnesses of one process."""
    ids = domain_ids(environ)
    return ids[(os.getpid() + offset) % len(ids)]


def worker_share(index, count):
    """The ids of worker ``index`` of ``count``: disjoint contiguous shares of
    :data:`USABLE_DOMAIN_IDS` (as equal as possible).

    Raises
    ------
    LPVError
        ``count`` workers cannot get an id each, or ``index`` is out of range.
    """
    n = len(USABLE_DOMAIN_IDS)
    if not 1 <= count <= n or not 0 <= index < count:
        raise LPVError(f"worker {index} of {count}: need 0 <= index < count <= {n}")
    lo, hi = index * n // count, (index + 1) * n // count
    return USABLE_DOMAIN_IDS[lo:hi]


def format_ids(ids):
    """``ids`` as a ``LPV_ROS_DOMAIN_IDS`` value (runs of consecutive ids as ``a-b``)."""
    runs, ids = [], sorted(ids)
    for i in ids:
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ",".join(f"{a}-{b}" if b > a else f"{a}" for a, b in runs)
