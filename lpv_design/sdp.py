"""The one place that runs a cvxpy problem with Clarabel and checks what came back.

cvxpy does not raise on an infeasible or failed problem: only ``problem.status`` says so
(docs/architecture.md, "Conventions"). Every SDP of the project goes through
:func:`solve_clarabel`, which names the solver, turns a solver failure into the caller's
exception naming the problem, and, given ``allowed``, raises on any other final status.

This module imports cvxpy (about a second); modules that use SDPs only in some functions
import it inside those functions so that ``import lpv_design...`` stays fast.
"""

from __future__ import annotations

import warnings

import cvxpy as cp

from lpv_design.errors import SynthesisError

#: statuses with a usable solution; callers that accept ``optimal_inaccurate`` re-check it
SOLVED = ("optimal", "optimal_inaccurate")

__all__ = ["SOLVED", "solve_clarabel"]


def solve_clarabel(problem: cp.Problem, what: str, *, error: type[Exception] = SynthesisError,
                   allowed=None, **options) -> str:
    """Solve ``problem`` with Clarabel and return its final status.

    Parameters
    ----------
    problem : cvxpy.Problem
        The problem; its variables hold the solution afterwards.
    what : str
        What is being solved (e.g. ``"analysis LMI at gamma=1.2"``), the start of every
        error message.
    error : exception class
        Raised (chained to cvxpy's ``SolverError``) when Clarabel stops without a status, and
        for a status outside ``allowed``.
    allowed : iterable of str, optional
        Final statuses the caller accepts (e.g. :data:`SOLVED`); ``None`` returns any status
        for the caller to interpret.
    **options
        Passed to ``problem.solve`` (Clarabel settings such as ``max_iter``).

    Returns
    -------
    str
        ``problem.status``.

    Raises
    ------
    error
        ``"{what}: solver CLARABEL failed (...)"`` or
        ``"{what}: solver CLARABEL returned status '...'"``.
    """
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate": the status says so and every caller checks it
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **options)
    except cp.error.SolverError as exc:
        raise error(f"{what}: solver CLARABEL failed ({exc})") from exc
    status = problem.status
    if allowed is not None and status not in allowed:
        raise error(f"{what}: solver CLARABEL returned status {status!r}")
    return status
