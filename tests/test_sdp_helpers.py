"""The shared SDP runner, the progress bar and the units module."""

import cvxpy as cp
import numpy as np
import pytest

from lpv_design.errors import SynthesisError
from lpv_design.progress import progress_bar
from lpv_design.sdp import SOLVED, solve_clarabel
from lpv_design.units import DEG, FT, G0
from lpv_design.validation.frequency import ValidationSolverError


def test_solve_clarabel_solves_an_sdp():
    # min t s.t. t I - A >= 0: the largest eigenvalue of A (independent: numpy)
    A = np.array([[2.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, -1.0]])
    t = cp.Variable()
    prob = cp.Problem(cp.Minimize(t), [t * np.eye(3) - A >> 0])
    assert solve_clarabel(prob, "lambda_max", allowed=SOLVED) == "optimal"
    assert t.value == pytest.approx(np.linalg.eigvalsh(A).max(), abs=1e-6)


def test_solve_clarabel_reports_infeasible_status():
    x = cp.Variable(2)
    prob = cp.Problem(cp.Minimize(cp.sum(x)), [x >= 1, cp.sum(x) <= 1])
    assert solve_clarabel(prob, "toy") == "infeasible"      # returned for the caller
    with pytest.raises(ValidationSolverError, match=r"toy LP: solver CLARABEL returned status 'infeasible'"):
        solve_clarabel(prob, "toy LP", error=ValidationSolverError, allowed=SOLVED)
    with pytest.raises(SynthesisError, match="status 'infeasible'"):
        solve_clarabel(prob, "toy LP", allowed=SOLVED)


def test_progress_bar_writes_stderr_only(capsys):
    bar = progress_bar(3, "dkd")
    bar.update(2)
    bar.set_postfix_str("mu 1.23")
    bar.close()
    out, err = capsys.readouterr()
    assert out == ""
    assert "dkd" in err and "mu 1.23" in err


def test_units():
    assert FT == 0.3048 and 15000 * FT == pytest.approx(4572.0, abs=1e-9)
    assert 180 * DEG == pytest.approx(np.pi, abs=0) and G0 == 9.80665
