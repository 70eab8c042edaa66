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
    (enforced by rclpy at declaration and on set for scalars; for a numeric
    array every element is checked here at declaration, array parameters
    being read-only); ``choices`` is listed in the constraints text and
    checked by :func:`check_choices` in the node's set-parameters callback.

    Raises
    ------
    rclpy.exceptions.InvalidParameterValueException
        A value outside its range (rclpy's text names the parameter, range and
        value).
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
            from rclpy.exceptions import InvalidParameterValueException

            raise InvalidParameterValueException(
                name, list(value), f"Parameter {name} elements {bad} out of range "
                f"[{rng[0]}, {rng[1]}]")
    return value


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
    and :class:`lpv_ros.demo_flight.LoopHarness` set 1 (the harness restores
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
    spin normally. A parameter outside its descriptor range
    (``InvalidParameterValueException``) is reported the same way.
    """
    import sys

    import rclpy
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException

    from lpv_design.errors import LPVError

    blas_threads(1)
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = node_class()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (LPVError, InvalidParameterValueException) as exc:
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
