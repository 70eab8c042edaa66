"""Small rclpy helpers shared by the nodes (parameter declaration, QoS, diagnostics)."""

from __future__ import annotations

import math

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from lpv_design.errors import LPVError

RELIABILITIES = ("reliable", "best_effort")


def data_qos(reliability="reliable", deadline_s=0.0, lease_s=0.0, depth=10):
    """QoS of a data topic: keep last ``depth``, ``reliability``; ``deadline_s`` / ``lease_s``
    > 0 add a DDS deadline and an AUTOMATIC liveliness lease (0: none, i.e. infinite).

    A publisher *offers* and a subscription *requests*; DDS matches them only if
    offered <= requested for both (an infinite request matches any offer) and a
    reliable request meets a reliable offer (docs/nodes.md "QoS").
    """
    kw = {}
    if deadline_s > 0:
        kw["deadline"] = Duration(nanoseconds=int(round(deadline_s * 1e9)))
    if lease_s > 0:
        kw["liveliness"] = LivelinessPolicy.AUTOMATIC
        kw["liveliness_lease_duration"] = Duration(nanoseconds=int(round(lease_s * 1e9)))
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE if reliability == "reliable"
                      else ReliabilityPolicy.BEST_EFFORT, **kw)


#: QoS of every data topic by default: reliable, keep last 10 (lockstep needs no loss)
DATA_QOS = data_qos()


def declare_qos(node, P):
    """Declare the data-topic QoS parameters into ``P``; returns ``(publish_qos, subscribe_qos)``.

    ``qos_reliability`` and ``qos_depth`` (keep last N) apply to the node's data
    subscriptions (its publishers stay reliable, keep last 10: they serve
    reliable and best-effort readers alike); ``qos_deadline_s`` and
    ``qos_liveliness_lease_s`` are offered by its publishers and requested by
    its subscriptions. All read-only.
    """
    ro = dict(read_only=True)
    P["qos_reliability"] = declare(node, "qos_reliability", "reliable", "reliability of the "
                                   "data subscriptions (best_effort: a lost sample is not "
                                   "resent, later samples are not held back)",
                                   choices=RELIABILITIES, **ro)
    P["qos_depth"] = declare(node, "qos_depth", 10, "history depth (keep last N) of the data "
                             "subscriptions; 1 = always the newest sample, no backlog",
                             int_range=(1, 1000), **ro)
    P["qos_deadline_s"] = declare(node, "qos_deadline_s", 0.0, "DDS deadline offered by the "
                                  "data publishers and requested by the subscriptions, s "
                                  "(0 = none)", float_range=(0.0, 60.0), **ro)
    P["qos_liveliness_lease_s"] = declare(node, "qos_liveliness_lease_s", 0.0, "AUTOMATIC "
                                          "liveliness lease offered/requested, s (0 = none)",
                                          float_range=(0.0, 60.0), **ro)
    pub = data_qos("reliable", P["qos_deadline_s"], P["qos_liveliness_lease_s"])
    sub = data_qos(P["qos_reliability"], P["qos_deadline_s"], P["qos_liveliness_lease_s"],
                   P["qos_depth"])
    return pub, sub


def declare(node, name, default, description, *, read_only=False, float_range=None,
            int_range=None, choices=None, additional=""):
    """Declare a parameter with a :class:`ParameterDescriptor` and return its value.

    ``float_range=(lo, hi)`` / ``int_range=(lo, hi)`` become descriptor ranges
    (enforced by rclpy at declaration and on set for scalars; for a numeric
    array every element is checked here at declaration, array parameters
    being read-only); ``choices`` is listed in the constraints text, checked
    here at declaration and by :func:`check_choices` in the node's
    set-parameters callback.

    Raises
    ------
    rclpy.exceptions.InvalidParameterValueException
        A scalar outside its range (rclpy's text names parameter, range, value).
    ParameterValueError
        An array element outside the range, or a value not in ``choices``.
    """
    constraints = additional
    if choices is not None:
        constraints = (constraints + "; " if constraints else "") + f"one of {list(choices)}"
    desc = ParameterDescriptor(name=name, description=description, read_only=read_only,
                               additional_constraints=constraints)
    if float_range is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]),
                                                        to_value=float(float_range[1]),
                                                        step=0.0)]
    if int_range is not None:
        desc.integer_range = [IntegerRange(from_value=int(int_range[0]),
                                           to_value=int(int_range[1]), step=1)]
    value = node.declare_parameter(name, default, desc).value
    rng = float_range if float_range is not None else int_range
    if rng is not None and isinstance(value, (list, tuple)):
        bad = [v for v in value if not rng[0] <= v <= rng[1]]
        if bad:
            raise ParameterValueError(f"parameter {name}: elements {bad} of {list(value)} out "
                                      f"of range [{rng[0]}, {rng[1]}]")
    if choices is not None and value not in choices:
        raise ParameterValueError(f"parameter {name} must be one of {list(choices)}, got "
                                  f"{value!r}")
    return value


class ParameterValueError(ValueError):
    """A start-up parameter value outside its choices or (array) range; the text names it."""


def check_choices(params, choices):
    """``SetParametersResult`` rejecting values outside ``choices[name]`` (or non-finite floats)."""
    for p in params:
        if p.name in choices and p.value not in choices[p.name]:
            return SetParametersResult(successful=False,
                                       reason=f"{p.name}={p.value!r} must be one of "
                                              f"{list(choices[p.name])}")
        if isinstance(p.value, float) and not math.isfinite(p.value):
            return SetParametersResult(successful=False,
                                       reason=f"{p.name}={p.value!r} must be finite")
    return SetParametersResult(successful=True)


def kv(key, value):
    """``diagnostic_msgs/KeyValue`` with ``str(value)``."""
    from diagnostic_msgs.msg import KeyValue

    return KeyValue(key=str(key), value=str(value))


def time_to_ns(stamp):
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _openblas_libs():
    """Paths of the OpenBLAS libraries loaded in this process (numpy's and scipy's)."""
    libs = set()
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                path = line.rsplit(" ", 1)[-1].strip()
                if "openblas" in path.lower() and ".so" in path:
                    libs.add(path)
    except OSError:
        pass
    return sorted(libs)


_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")
_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
            "openblas_get_num_threads64_", "openblas_get_num_threads")


def blas_threads(n=None):
    """Get (``n=None``) or set the thread count of every loaded OpenBLAS.

    The controller and plant work on matrices of size ~10, where OpenBLAS
    threads only contend with the executor threads: on the 2-core test machine
    one controller sample took 7.7 ms median with the default threads and
    0.29 ms with one (bench/ros_loop.py, docs/nodes.md). The nodes' ``main()``
    and :class:`sim_nodes.demo_flight.LoopHarness` set 1 (the harness restores
    the previous value on exit).

    Returns
    -------
    dict library path -> previous thread count
    """
    import ctypes

    prev = {}
    for path in _openblas_libs():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        get = next((getattr(lib, g) for g in _GETTERS if hasattr(lib, g)), None)
        put = next((getattr(lib, s) for s in _SETTERS if hasattr(lib, s)), None)
        if get is None or put is None:
            continue
        get.restype = ctypes.c_int
        prev[path] = int(get())
        if n is not None:
            put.argtypes = [ctypes.c_int]
            put(int(n))
    return prev


def restore_blas_threads(prev):
    """Undo :func:`blas_threads` (``prev`` as it returned)."""
    import ctypes

    for path, n in prev.items():
        lib = ctypes.CDLL(path)
        put = next((getattr(lib, s) for s in _SETTERS if hasattr(lib, s)), None)
        if put is not None:
            put.argtypes = [ctypes.c_int]
            put(int(n))


def _context_going_down(rclpy, timeout):
    """True once ``rclpy.ok()`` turns false within ``timeout`` s (polled every 10 ms)."""
    import time

    end = time.monotonic() + timeout
    while rclpy.ok():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


def run_node(node_class, args=None):
    """The ``main()`` of every node: init, spin, clean shutdown (Jazzy: no context manager).

    BLAS is limited to one thread first (small matrices: threads only contend,
    docs/nodes.md). A configuration error raised while constructing the node
    (:class:`~lpv_design.errors.LPVError`, e.g. a bad model file) is printed
    as one line and gives exit status 2; Ctrl-C and external shutdown end the
    spin normally. A parameter outside its range or choices
    (``InvalidParameterValueException``, :class:`ParameterValueError`) is
    reported the same way.
    """
    import sys

    import rclpy
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException

    blas_threads(1)
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = node_class()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (LPVError, InvalidParameterValueException, ParameterValueError) as exc:
        sys.stderr.write(f"{node_class.__name__}: {exc}\n")
        status = 2
    except RuntimeError:
        # rclpy race at SIGINT: a take in flight while the signal handler's thread shuts the
        # context down raises "Unable to convert call argument" instead of
        # ExternalShutdownException (1 run in 4 of tests/test_ros_install.py, where rclpy.ok()
        # was still true at the except). Only swallowed when the context goes down within 1 s.
        if not _context_going_down(rclpy, 1.0):
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
