"""Small rclpy helpers shared by the nodes (parameter declaration, QoS, diagnostics)."""

from __future__ import annotations

import math

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

#: QoS of every data topic: reliable, keep last 10 (lockstep needs no loss)
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE)


def declare(node, name, default, description, *, read_only=False, float_range=None,
            int_range=None, choices=None, additional=""):
    """Declare a parameter with a :class:`ParameterDescriptor` and return its value.

    ``float_range=(lo, hi)`` / ``int_range=(lo, hi)`` become descriptor ranges
    (enforced by rclpy on set); ``choices`` is listed in the constraints text
    and checked by :func:`check_choices` in the node's set-parameters callback.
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
    return node.declare_parameter(name, default, desc).value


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
