"""Wrong models are invalidated on recorded flights of the stack (issue 15 acceptance).

Flights: the stack's closed loop (nonlinear F-16 plant simulation, controller
runtime, pilot multisine) in offline lockstep, recorded as rosbag2 with the
pilot's excitation message (:mod:`sim_nodes.validation_flights`). Each model file
states its hypothesis (real ``elevator_eff`` bound, operating point) and is
judged by ``lpv-design validate`` with no other option. The default suite runs
a representative subset on one short flight; ``-m slow`` runs the whole matrix
(:data:`lpv_design.problems.validation_cases.MATRIX`) on the three flights of
docs/validation.md.
"""

import pytest
from _ros_fixtures import write_pi_controller

from lpv_design.problems.validation_cases import MATRIX
from sim_nodes import validation_flights as VF

#: default-suite subset: the true model, inside the declared 20 %, and one of each wrong kind
SUBSET = ("true", "eff0.9", "eff1.1", "eff0.8", "eff1.25", "eff10", "sign", "delay30",
          "wsp1.4")


@pytest.fixture(scope="module")
def controller(tmp_path_factory):
    d = tmp_path_factory.mktemp("matrix")
    return d, write_pi_controller(d / "pi.yaml", kp=2.0, ki=8.0)


def _check(results):
    bad = [r for r in results if r["invalidated"] != r["expect"]]
    for r in results:
        print(f"{r['flight']} {r['label']:30s} bound {r['bound']:.2f}: gamma {r['gamma_max']:.3f}"
              f" (complex relaxation {r['gamma_complex']:.3f}) -> "
              f"{'invalidated' if r['invalidated'] else 'not invalidated'}")
    assert not bad, [(r["flight"], r["row"], r["gamma_max"]) for r in bad]


def test_matrix_subset_on_a_short_flight(controller):
    d, ctrl = controller
    flight = VF.Flight("A20", 0.6, 4572.0, 0.015, 20.0)
    bag = VF.record(flight, ctrl, d)
    rows = [r for r in MATRIX if r[0] in SUBSET]
    _check(VF.run_matrix({flight: bag}, d, rows))


@pytest.mark.slow
def test_full_matrix_on_three_flights(controller):
    d, ctrl = controller
    bags = {f: VF.record(f, ctrl, d) for f in VF.FLIGHTS}
    _check(VF.run_matrix(bags, d))
