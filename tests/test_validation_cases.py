"""Table V-1 style cases: true perturbations pass, wrong models are invalidated, and each
case's γ_max and witness maximum are the figures docs/validation.md's table quotes."""

import re
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

from lpv_design.problems import validation_cases as cases

DOC = Path(__file__).resolve().parents[1] / "docs" / "validation.md"

IDS = [c["id"] for c in cases.CASES]


#: the longest case (25 s in CI) runs in the slow suite; the others keep both verdicts
SLOW_CASES = {"4"}


def quoted_gammas(case_id):
    """γ_max (certified) and witness max that docs/validation.md's case table quotes."""
    m = re.search(rf"^\| {re.escape(case_id)} \|.*\| ([\d.]+) \| ([\d.]+) \| [\d.]+ \|$",
                  DOC.read_text(), flags=re.M)
    assert m, f"docs/validation.md: no row for case {case_id}"
    return m.groups()


def check_quoted(case_id, res):
    """The table's figures are this run's, to the digits quoted."""
    for written, value in zip(quoted_gammas(case_id), (res.gamma_max, np.max(res.gamma_upper))):
        half = 0.5 * 10.0 ** Decimal(written).as_tuple().exponent
        assert abs(float(written) - value) <= half * (1 + 1e-9), (case_id, written, value)


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c["id"] in SLOW_CASES
                                  else c for c in cases.CASES], ids=IDS)
def test_case_verdict(case):
    res, _ = cases.run_case(case)
    check_quoted(case["id"], res)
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
    check_quoted(case["id"], res)
    assert res.invalidated == case["expect"], (case["id"], case["why"], res.gamma_max)
    if case["expect"]:
        assert res.gamma_max > 1.1
    else:
        assert np.all(res.gamma_upper <= 1.0 + res.tol)
