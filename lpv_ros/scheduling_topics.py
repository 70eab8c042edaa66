"""Which ROS topic carries which scheduling parameter, and ``NAME=VALUE`` node parameters
(ROS-free; used by scheduler_node and plant_node).

A node's ``scheduling_topics`` parameter is a string array of ``NAME=TOPIC``
items (e.g. ``["mach=/flight/mach", "altitude=/flight/altitude"]``). Per
scheduling block ``NAME`` of the controller (or plant model) file the topic is,
in this order:

1. the ``scheduling_topics`` item of that name;
2. the file's ``meta.scheduling.NAME.topic`` (e.g. ``meta: {scheduling:
   {M: {topic: /air_data/mach}}}``);
3. ``/flight/NAME``.

Topics carry SI values; the runtime converts them into the block's units.
"""

from __future__ import annotations

import math

from lpv_design.errors import ModelFileError

#: prefix of the default topic of a scheduling parameter
DEFAULT_PREFIX = "/flight/"


def parse_topic_items(items, parameter="scheduling_topics"):
    """``{NAME: TOPIC}`` from ``NAME=TOPIC`` strings.

    Parameters
    ----------
    items : sequence of str or None
    parameter : str
        Named in errors.

    Raises
    ------
    ValueError
        An item without ``=``, an empty name or topic, or a name given twice (the
        message names the parameter and the item).
    """
    return _parse_items(items, parameter, str, "mach=/flight/mach")


def parse_value_items(items, parameter):
    """``{NAME: float}`` from ``NAME=VALUE`` strings (e.g. ``scheduling_values``).

    Raises
    ------
    ValueError
        As :func:`parse_topic_items`, or a value that is not a finite number.
    """
    def number(text):
        v = float(text)
        if not math.isfinite(v):
            raise ValueError
        return v

    return _parse_items(items, parameter, number, "mach=0.6")


def _parse_items(items, parameter, convert, example):
    out = {}
    for item in items or ():
        name, sep, value = str(item).partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise ValueError(f"parameter {parameter}: item {item!r} is not NAME=VALUE "
                             f"(e.g. {example!r})")
        if name in out:
            raise ValueError(f"parameter {parameter}: {name!r} given twice ({out[name]!r} and "
                             f"{value!r})")
        try:
            out[name] = convert(value)
        except ValueError:
            raise ValueError(f"parameter {parameter}: item {item!r}: {value!r} is not a finite "
                             f"number") from None
    return out


def meta_topics(meta, source, units=None):
    """``{NAME: TOPIC}`` from a file's ``meta.scheduling`` (``{}`` when absent).

    Parameters
    ----------
    meta : mapping or None
    source : str
        The file, named in errors.
    units : mapping, optional
        ``{block name: units}``: a ``meta.scheduling.NAME.units`` (as the design
        commands record) must agree with its block's.

    Raises
    ------
    ModelFileError
        ``meta.scheduling`` not a mapping of mappings, a ``topic`` that is not a
        non-empty string, or recorded units that differ from the block's (names the
        file and field).
    """
    sched = (meta or {}).get("scheduling")
    if sched is None:
        return {}
    if not isinstance(sched, dict):
        raise ModelFileError(f"{source}: field 'meta.scheduling': expected a mapping NAME -> "
                             f"{{topic: ...}}, got {sched!r}")
    out = {}
    for name, entry in sched.items():
        if not isinstance(entry, dict):
            raise ModelFileError(f"{source}: field 'meta.scheduling.{name}': expected a "
                                 f"mapping, got {entry!r}")
        recorded = entry.get("units")
        if units and name in units and recorded is not None and recorded != units[name]:
            raise ModelFileError(f"{source}: field 'meta.scheduling.{name}.units': "
                                 f"{recorded!r} differs from the units of block {name!r} "
                                 f"({units[name]!r})")
        if "topic" in entry:
            topic = entry["topic"]
            if not isinstance(topic, str) or not topic.strip():
                raise ModelFileError(f"{source}: field 'meta.scheduling.{name}.topic': "
                                     f"expected a topic name, got {topic!r}")
            out[name] = topic.strip()
    return out


def resolve_topics(names, items, meta=None, source="file", units=None):
    """Topic per scheduling parameter and where it came from.

    Parameters
    ----------
    names : sequence of str
        Scheduling block names of the file.
    items : sequence of str or None
        The ``scheduling_topics`` parameter (:func:`parse_topic_items`).
    meta : mapping, optional
        The file's ``meta`` (:func:`meta_topics`).
    source : str
        The file, named in errors.
    units : mapping, optional
        ``{name: units}`` of the blocks, checked against ``meta`` (:func:`meta_topics`).

    Returns
    -------
    topics : dict
        ``{name: topic}`` in ``names`` order.
    origin : dict
        ``{name: "parameter" | "meta" | "default"}``.
    unused : list of str
        ``scheduling_topics`` names that are not blocks of the file.
    """
    given = parse_topic_items(items)
    from_meta = meta_topics(meta, source, units)
    topics, origin = {}, {}
    for name in names:
        if name in given:
            topics[name], origin[name] = given[name], "parameter"
        elif name in from_meta:
            topics[name], origin[name] = from_meta[name], "meta"
        else:
            topics[name], origin[name] = DEFAULT_PREFIX + name, "default"
    return topics, origin, sorted(set(given) - set(names))
