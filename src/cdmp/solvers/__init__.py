"""Solvers of the CDMP problem: :func:`solve` dispatches to a method, ``exact``
(:mod:`cdmp.solvers.exact`) or ``collocation`` (:mod:`cdmp.solvers.collocation`). Each returns a
:class:`~cdmp.result.Result` through :func:`~cdmp.solvers.shared.conclude`, which runs the shared
continuous-time certificate.

How a run ended is a :class:`SolverStatus` (:mod:`cdmp.solvers._status`); what both solvers share
(the certificate and the result, the multi-start policy, the initial guesses) is in
:mod:`cdmp.solvers.shared`.

This module imports nothing heavy: the command line reads :data:`METHODS` from it before it knows
whether a command solves anything.
"""

from __future__ import annotations

import math

from ..errors import FieldError
from ._status import Outcome, SolverStatus, status_of

__all__ = ["solve", "METHODS", "DEFAULT_TIME_LIMIT", "time_budget", "Outcome", "SolverStatus", "status_of"]

METHODS = ("exact", "collocation")
"""Names of the solvers :func:`solve` takes."""
DEFAULT_TIME_LIMIT = {"exact": 10.0, "collocation": 60.0}
"""Seconds one solve may take, per method, unless told otherwise: well above what certified scenes
take, so that only scenes nothing certifies meet it (benchmarks/README.md)."""


def solve(problem, method="exact", time_limit=None, **options):
    """Solve a CDMP problem.

    Parameters
    ----------
    problem : Problem
    method : {"exact", "collocation"}
        ``exact``: the condensed NLP in ``zeta`` alone (default); ``collocation``: the paper's
        direct collocation with IPOPT.
    time_limit : float, optional
        Seconds the solve may take (default :data:`DEFAULT_TIME_LIMIT`). When they run out, the
        first certified motion found is returned, else a ``solver_failed`` result that says so.
    **options
        Passed to the method (e.g. ``n_points``).

    Returns
    -------
    Result
    """
    if method == "exact":
        from .exact import solve as run
    elif method == "collocation":
        from .collocation import solve as run
    else:
        raise FieldError("method", f"must be one of {METHODS}, got {method!r}")
    result = run(problem, time_limit=time_limit, **options)
    if not result.certified:
        result.message += _limits_hint(problem)
    return result


def _limits_hint(problem):
    """What the message of a result that is not certified adds when the nominal motion itself
    breaks a speed or acceleration limit (an arm's data-sheet limits apply unless the scenario
    sets its own): the demonstration may be too fast for them, whatever the obstacles. On the
    robot audits, the Gen3 scenes that ended so had nominal motions up to 3.6 times over its
    acceleration limit."""
    limits = problem.limits
    if limits.max_speed is None and limits.max_acceleration is None:
        return ""
    t, y, yd, ydd = problem.dmp.rollout(problem.t_end)
    broken = [b for b in problem.violations(t, y, yd, ydd) if b.startswith(("max_speed", "max_acceleration"))]
    if not broken:
        return ""
    return (
        f"; the demonstrated motion itself breaks the limits ({'; '.join(broken)}): a slower "
        "demonstration (a larger tau) or looser limits may be needed"
    )


def time_budget(time_limit, method):
    """``time_limit`` checked (``None``: the method's default); seconds > 0."""
    try:
        limit = float(DEFAULT_TIME_LIMIT[method] if time_limit is None else time_limit)
    except (TypeError, ValueError):
        limit = math.nan
    if not (math.isfinite(limit) and limit > 0):
        raise FieldError("time_limit", f"must be a number of seconds > 0, got {time_limit!r}")
    return limit
