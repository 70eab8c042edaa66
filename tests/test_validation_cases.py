"""Table V-1 style cases: true perturbations pass, wrong models are invalidated."""

import numpy as np
import pytest

from lpv_design.problems import validation_cases as cases

IDS = [c["id"] for c in cases.CASES]


#: the longest case (25 s in CI) runs in the slow suite; the others keep both verdicts
SLOW_CASES = {"4"}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c["id"] in SLOW_CASES
                                  else c for c in cases.CASES], ids=IDS)
def test_case_verdict(case):
    res, _ = cases.run_case(case)
    assert res.invalidated == case["expect"], (case["id"], case["why"], res.gamma_max)
    if case["expect"]:
        # clearly above the tolerance band, not a numerical accident
        assert res.gamma_max > 1.2
    else:
        # the data are explained by an explicit witness at level <= 1 everywhere
        assert np.all(res.gamma_upper <= 1.0 + res.tol), np.max(res.gamma_upper)
        assert not res.inconclusive.any()


_NL_RECORDS = {}


@pytest.mark.parametrize("case", cases.NL_CASES, ids=[c["id"] for c in cases.NL_CASES])
def test_nonlinear_plant_case_verdict(case):
    res, _ = cases.run_nl_case(case, _NL_RECORDS)
    assert res.invalidated == case["expect"], (case["id"], case["why"], res.gamma_max)
    if case["expect"]:
        assert res.gamma_max > 1.1
    else:
        assert np.all(res.gamma_upper <= 1.0 + res.tol)
