"""Lifecycle and parameters through the standard ROS 2 services, over DDS.

* ``scheduler_node`` started as ``ros2 run`` starts it (its wrapper from an
  ``env -i`` shell that sourced only ``setup.bash``, plus what a ros2cli from
  another environment leaves behind: tests/_env_i.py) with ``autostart:
  false``, driven through ``/scheduler_node/change_state`` and
  ``/scheduler_node/get_state`` (lifecycle_msgs), as ``ros2 lifecycle set/get``
  does: configure / activate / deactivate / cleanup / shutdown, an invalid
  transition, a failing configure.
* every numeric parameter of the four nodes has a range in its descriptor
  (``/<node>/describe_parameters``); an out-of-range ``/<node>/set_parameters``
  is rejected with a reason naming the parameter, the range and the value, and
  the value stays; out of range at start-up the node exits with status 2 and
  one line.
"""

import subprocess
import sys
import threading
import time

import pytest
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python

from _env_i import ROOT, env_i_session, poison_pythonpath, stop
from _ros_fixtures import trim_table, write_pi_controller
from lpv_ros import ros_layout
from sim_nodes.demo_flight import LoopHarness, default_domain_id

pytestmark = [pytest.mark.ros, pytest.mark.realtime]
NUMERIC = {ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER,
           ParameterType.PARAMETER_DOUBLE_ARRAY, ParameterType.PARAMETER_INTEGER_ARRAY}


class Services:
    """Blocking service calls from the harness's recorder node (its executor spins them)."""

    def __init__(self, harness):
        self.node = harness.recorder
        self.clients = {}

    def __call__(self, srv_type, name, request, timeout=15.0):
        cli = self.clients.get(name)
        if cli is None:
            cli = self.clients[name] = self.node.create_client(srv_type, name)
            if not cli.wait_for_service(timeout_sec=60.0):
                raise TimeoutError(f"service {name} not available after 60 s")
        fut = cli.call_async(request)
        end = time.monotonic() + timeout
        while not fut.done():
            if time.monotonic() > end:
                raise TimeoutError(f"no response from {name} in {timeout} s")
            time.sleep(0.01)
        return fut.result()

    def state(self, node):
        s = self(GetState, f"/{node}/get_state", GetState.Request()).current_state
        return s.id, s.label

    def transition(self, node, tid):
        req = ChangeState.Request()
        req.transition.id = tid
        return self(ChangeState, f"/{node}/change_state", req).success

    def set(self, node, **values):
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                for k, v in values.items()])
        return self(SetParameters, f"/{node}/set_parameters", req).results

    def get(self, node, name):
        v = self(GetParameters, f"/{node}/get_parameters",
                 GetParameters.Request(names=[name])).values[0]
        return parameter_value_to_python(v)


class InputFeeder:
    """Publishes all four scheduler inputs at 100 Hz from a thread while in a ``with``."""

    def __init__(self, harness):
        self.h = harness
        self._stop = threading.Event()

    def __enter__(self):
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        return self

    def _run(self):
        while not self._stop.wait(0.01):
            for key, value in (("mach", 0.6), ("altitude", 4572.0), ("q", 0.0),
                               ("q_cmd", 0.02)):
                self.h.publish(key, value)

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join(5.0)


def _count(h):
    with h._cond:
        return len(h.rec.data["elevator"])


def _diag_state(h, after):
    """Latest scheduler diagnostics received after monotonic time ``after``."""
    h.wait_for(lambda r: any(d[0] > after and d[1].startswith("scheduler_node")
                             for d in r.diagnostics), 10.0, "scheduler diagnostics")
    return h.latest_diag("scheduler_node")


def test_lifecycle_through_change_state(tmp_path):
    prefix = tmp_path / "prefix"
    ros_layout.install(prefix)
    domain = default_domain_id(41)
    env = poison_pythonpath(env_i_session(tmp_path, prefix, domain), tmp_path)
    ctrl = write_pi_controller(tmp_path / "pi.yaml", trim=trim_table(), kp=2.0, ki=8.0)
    wrapper = ros_layout.resolve("lpv_ros", "scheduler_node", env=env)
    proc = subprocess.Popen([str(wrapper), "--ros-args", "--params-file",
                             str(ROOT / "params" / "scheduler_node.yaml"),
                             "-p", "autostart:=false", "-p", f"controller_file:={ctrl}",
                             "-p", "diagnostics_period_s:=0.2"],
                            env=env, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    procs = {"scheduler_node": proc}
    node = "scheduler_node"
    try:
        with LoopHarness(domain_id=domain) as h, InputFeeder(h):
            svc = Services(h)
            assert svc.state(node) == (State.PRIMARY_STATE_UNCONFIGURED, "unconfigured")
            avail = svc(GetAvailableTransitions, f"/{node}/get_available_transitions",
                        GetAvailableTransitions.Request()).available_transitions
            assert "configure" in {t.transition.label for t in avail}
            # invalid transition: refused, state unchanged
            assert svc.transition(node, Transition.TRANSITION_ACTIVATE) is False
            assert svc.state(node)[1] == "unconfigured"

            assert svc.transition(node, Transition.TRANSITION_CONFIGURE) is True
            assert svc.state(node) == (State.PRIMARY_STATE_INACTIVE, "inactive")
            t = time.monotonic()
            n0 = _count(h)
            time.sleep(0.5)
            assert _count(h) == n0, "inactive: the lifecycle publisher must not publish"
            assert _diag_state(h, t)[4]["state"] == "inactive"

            assert svc.transition(node, Transition.TRANSITION_ACTIVATE) is True
            assert svc.state(node) == (State.PRIMARY_STATE_ACTIVE, "active")
            h.wait_for(lambda r: len(r.data["elevator"]) > n0 + 20, 10.0,
                       "elevator commands while active")
            d = _diag_state(h, time.monotonic())
            assert d[4]["state"] == "active" and d[4]["mode"] == "control"

            assert svc.transition(node, Transition.TRANSITION_DEACTIVATE) is True
            assert svc.state(node)[1] == "inactive"
            time.sleep(0.2)
            n1 = _count(h)
            time.sleep(0.5)
            assert _count(h) == n1, "deactivated: no more commands"

            assert svc.transition(node, Transition.TRANSITION_CLEANUP) is True
            assert svc.state(node)[1] == "unconfigured"
            d = _diag_state(h, time.monotonic())
            assert d[4]["state"] == "unconfigured" and "controller_kind" not in d[4]

            # a failing configure: stays unconfigured, ERROR names the file
            missing = tmp_path / "missing.yaml"
            assert svc.set(node, controller_file=str(missing))[0].successful
            assert svc.transition(node, Transition.TRANSITION_CONFIGURE) is False
            assert svc.state(node)[1] == "unconfigured"
            d = _diag_state(h, time.monotonic())
            assert d[2] == 2 and str(missing) in d[3], d

            assert svc.set(node, controller_file=str(ctrl))[0].successful
            assert svc.transition(node, Transition.TRANSITION_CONFIGURE) is True
            assert svc.transition(node, Transition.TRANSITION_ACTIVATE) is True
            h.wait_for(lambda r: len(r.data["elevator"]) > n1 + 20, 10.0,
                       "commands after re-configure + activate")
            assert svc.transition(node, Transition.TRANSITION_ACTIVE_SHUTDOWN) is True
            assert svc.state(node) == (State.PRIMARY_STATE_FINALIZED, "finalized")
        assert proc.poll() is None, proc.stdout.read()
    finally:
        out = stop(procs)
    rc, text = out[node]
    assert rc == 0, text[-3000:]
    assert "fake python3" not in text and "foreign rclpy" not in text


@pytest.fixture(scope="module")
def four_nodes(tmp_path_factory):
    """plant, pilot, scheduler and validator in one harness (realtime)."""
    from lpv_design.io import write_lft
    from lpv_design.problems.validation_cases import linearised_f16_model
    from lpv_ros.validator_node import ValidatorNode

    d = tmp_path_factory.mktemp("params")
    ctrl = write_pi_controller(d / "pi.yaml", trim=trim_table(), kp=2.0, ki=8.0)
    model = d / "model.yaml"
    write_lft(model, linearised_f16_model(sensor_corner=100.0), kind="plant", name="f16_lin",
              bounds={"elevator_eff": 0.1})    # the hypothesis is in the file (issue 15)

    def validator(ctx):
        return ValidatorNode(context=ctx,
                             parameter_overrides=[Parameter("model_file", value=str(model))])

    with LoopHarness(plant={"model": "f16_paper_lpv"}, pilot={},
                     scheduler={"controller_file": str(ctrl), "autostart": True},
                     extra_nodes=[("validator", validator)],
                     domain_id=default_domain_id(43)) as h:
        yield h, Services(h)


NODES = ("scheduler_node", "validator_node", "plant_node", "pilot_node")


@pytest.mark.parametrize("node", NODES)
def test_every_numeric_parameter_has_a_range(four_nodes, node):
    _, svc = four_nodes
    names = svc(ListParameters, f"/{node}/list_parameters",
                ListParameters.Request()).result.names
    descs = svc(DescribeParameters, f"/{node}/describe_parameters",
                DescribeParameters.Request(names=list(names))).descriptors
    numeric = [dsc for dsc in descs if dsc.type in NUMERIC]
    assert len(numeric) >= 3, [dsc.name for dsc in descs]
    missing = [dsc.name for dsc in numeric
               if not (dsc.floating_point_range or dsc.integer_range)]
    assert not missing, f"{node}: numeric parameters without a range: {missing}"
    for dsc in numeric:
        rng = (dsc.floating_point_range or dsc.integer_range)[0]
        assert rng.from_value < rng.to_value, (dsc.name, rng)


#: a writable numeric parameter per node (pilot: all read-only) -> (out of range, in range)
WRITABLE = {"scheduler_node": ("elevator_limit_rad", 5.0, 0.3),
            "validator_node": ("warn_level", 1.5, 0.8),
            "plant_node": ("max_steps", -5, 0),
            "pilot_node": ("amplitude", 10.0, None)}


@pytest.mark.parametrize("node", NODES)
def test_out_of_range_set_parameters_is_rejected_with_a_reason(four_nodes, node):
    _, svc = four_nodes
    name, bad, good = WRITABLE[node]
    before = svc.get(node, name)
    res = svc.set(node, **{name: bad})[0]
    assert not res.successful
    if node == "pilot_node":
        assert "read-only" in res.reason and name in res.reason, res.reason
    else:
        assert name in res.reason and "out of range" in res.reason and str(bad) in res.reason, \
            res.reason
    assert svc.get(node, name) == before
    if good is not None:
        assert svc.set(node, **{name: good})[0].successful
        assert svc.get(node, name) == good
        assert svc.set(node, **{name: before})[0].successful


def test_out_of_range_at_start_up_exits_with_one_line(tmp_path):
    env = {"ROS_DOMAIN_ID": str(default_domain_id(45)), "HOME": str(tmp_path),
           "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)}
    for module, arg, name in (("sim_nodes.pilot_node", "amplitude:=10.0", "amplitude"),
                              ("sim_nodes.pilot_node", "frequencies_hz:=[0.5,5000.0]",
                               "frequencies_hz"),
                              ("sim_nodes.plant_node", "rate_hz:=0.0", "rate_hz")):
        p = subprocess.run([sys.executable, "-m", module, "--ros-args", "-p", arg],
                           capture_output=True, text=True, timeout=60, env=env)
        assert p.returncode == 2, (arg, p.stderr[-2000:])
        err = p.stderr.strip().splitlines()
        assert len(err) == 1 and name in err[0] and "range" in err[0], p.stderr
