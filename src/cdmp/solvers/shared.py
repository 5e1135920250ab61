"""What both solvers share: the certificate and the :class:`~cdmp.result.Result`
(:func:`conclude`), the multi-start policy (:func:`first_certified`) over :class:`Start` records
and its initial guesses, and one BLAS thread (:func:`one_blas_thread`).

Both solvers are local (IPOPT / SQP). When an obstacle blocks the nominal path, a local solver
started from the nominal motion can stall at a point where the obstacle's gradient pushes the
motion along the path rather than around it, and report local infeasibility. The shared strategy
(:func:`initial_guesses`) is a multi-start over *detours*: the nominal motion displaced around the
worst violation, in every direction perpendicular to the motion there, by just enough to clear it.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._cache import RecentCache
from ..certify import certify
from ..result import Result
from ..screen import first_stride, screen
from ._status import Outcome, time_limit_status

BLOCKING_COSINE = 0.7
"""|cos| of the angle between the gradient of ``h`` and the motion above which the path counts as
blocked (45 degrees)."""
CLEARING_STRIDE = 8
"""Points between the first evaluations of ``h`` on a shifted stretch (:func:`_smallest_clearings`),
where most amplitudes fail; times :func:`~cdmp.screen.first_stride` (16 for an arm): where ``h`` is
costly the screening of the whole stretch rejects an amplitude for less."""
LARGE_PROBLEM = 64
"""Entries of ``zeta`` from which the exact method runs BLAS on one thread through threadpoolctl,
where NumPy's own OpenBLAS cannot be told directly (:func:`one_blas_thread`)."""
_AMPLITUDES = np.geomspace(0.01, 3.0, 40)
"""Amplitudes a detour tries, in units of the motion's size, smallest first."""
_GRAMS = RecentCache(8)
"""``(responses, A^T A)`` by the identity of the sensitivities (:func:`_gram`); each entry holds
them, so no other object can take their identity while it is kept."""
_VIOLATIONS = RecentCache(2)
"""``(problem, responses, nominal, h, violation)`` by the identity of the first four
(:func:`_worst_violation`), which each entry holds likewise."""
_BLAS = {}
"""Found on first use: NumPy's OpenBLAS functions (``"numpy"``, :func:`_numpy_openblas`) and
threadpoolctl's controller (``"threadpoolctl"``)."""


def _numpy_openblas():
    """``(get, set)`` of the number of threads of the OpenBLAS that NumPy's wheels bundle (ctypes
    functions), or ``None`` if this NumPy runs on another BLAS. Found by its file next to NumPy,
    which is cheaper than threadpoolctl's search of every loaded library."""
    import ctypes
    import os

    base = os.path.dirname(np.__file__)
    # listed rather than globbed: the first glob of a process imports fnmatch and compiles its
    # patterns (0.5 ms)
    folders = [base + ".libs", os.path.join(base, ".dylibs")]
    found = [os.path.join(f, name) for f in folders if os.path.isdir(f) for name in sorted(os.listdir(f))]
    for path in (p for p in found if "openblas" in os.path.basename(p)):
        lib = ctypes.CDLL(path)
        for prefix, suffix in (("scipy_openblas", "64_"), ("openblas", "64_"), ("openblas", "")):
            get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
            put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
            if get is not None and put is not None:
                put.argtypes = [ctypes.c_int]
                return get, put
    return None


@contextlib.contextmanager
def _threads(get, put, n):
    before = get()
    put(n)
    try:
        yield
    finally:
        put(before)


def one_blas_thread(problem):
    """A context in which NumPy's BLAS runs on one thread. The exact method's linear algebra is
    dense and small (a few hundred unknowns at most), so OpenBLAS's threads only wait for each
    other, and on a busy machine for a core. Without NumPy's bundled OpenBLAS it goes
    through threadpoolctl, and only from :data:`LARGE_PROBLEM` unknowns (its search for the
    libraries costs more than a small plan)."""
    if "numpy" not in _BLAS:
        _BLAS["numpy"] = _numpy_openblas()
    if _BLAS["numpy"] is not None:
        return _threads(*_BLAS["numpy"], 1)
    if problem.dmp.weights.size < LARGE_PROBLEM:
        return contextlib.nullcontext()
    if "threadpoolctl" not in _BLAS:
        from threadpoolctl import ThreadpoolController

        _BLAS["threadpoolctl"] = ThreadpoolController()
    return _BLAS["threadpoolctl"].limit(limits=1, user_api="blas")


def conclude(problem, zeta, status, solver, build_s, solve_s):
    """Certify the motion with weights ``w - zeta`` and assemble the :class:`Result`.

    ``certified`` needs both the safety certificate and every requested bound of the problem
    (:meth:`Problem.violations`); a safe motion that breaks a bound is ``unsafe``, with the reason.

    Parameters
    ----------
    problem : Problem
    zeta : array, shape (n_basis, d)
    status : SolverStatus
        How the solver's run ended.
    solver : dict
        Must hold ``method``, ``n_points`` and ``iterations``; the result's ``solver`` gets it
        with the entries of :meth:`SolverStatus.record`.
    build_s, solve_s : float
        Seconds spent building and solving.
    """
    t0 = time.perf_counter()
    dmp = problem.dmp.with_task(weights=problem.dmp.weights - zeta)
    cert = certify(dmp, problem.safe_set, problem.t_end, goal_tolerance=problem.goal_tol)
    t, y, yd, ydd = cert.motion
    broken = problem.violations(t, y, yd, ydd)
    certify_s = time.perf_counter() - t0
    said = f"the solver reported '{status.message}'"
    if cert.certified and broken:
        verdict = {Outcome.SUCCESS: "unsafe", Outcome.INFEASIBLE: "infeasible"}.get(
            status.outcome, "solver_failed"
        )
        message = (
            f"{said}; the motion is proved to stay in the safe set, but it breaks what was "
            "asked: " + "; ".join(broken)
        )
    elif cert.certified:
        verdict = "certified"
        message = cert.reason if status.success else f"{said}, but the motion it returned is " + cert.reason
    elif status.success:
        verdict, message = "unsafe", f"the solver converged but the certificate fails: {cert.reason}"
    elif status.outcome is Outcome.INFEASIBLE:
        verdict, message = "infeasible", f"the solver reports the problem locally infeasible; {cert.reason}"
    else:
        verdict, message = "solver_failed", f"the solver stopped with '{status.message}'; {cert.reason}"
    timing = {
        "build_s": build_s,
        "solve_s": solve_s,
        "certify_s": certify_s,
        "total_s": build_s + solve_s + certify_s,
    }
    return Result(
        status=verdict,
        message=message,
        dmp=dmp,
        weights_nominal=problem.dmp.weights,
        zeta=np.asarray(zeta),
        trajectory={"t": t, "y": y, "yd": yd},
        certificate=cert,
        timing=timing,
        solver={**solver, **status.record()},
    )


@dataclass(frozen=True)
class Start:
    """An initial guess for ``zeta`` (n_basis, d), named as the result reports it (``nominal``,
    ``detour 2``, ``previous``), and the NLP solver to run from it (``None``: the method's own)."""

    name: str
    zeta: np.ndarray
    solver: str | None = None

    @property
    def label(self):
        """``name``, or ``name / solver``: the result's ``solver['start_used']``."""
        return self.name if self.solver is None else f"{self.name} / {self.solver}"


def first_certified(starts, attempt, t_start, deadline=np.inf, limit=None):
    """The shared multi-start policy: try ``starts`` in order until a result is certified.

    The order is the nominal motion (or a previous solution) first, then detours from the
    smallest displacement up, so the first certified result is normally also the least perturbed.
    It ends the search whether or not its solver converged (its status says which): at the
    barrier rate asked, only with the rate relaxed, or not at all (a line search that found no
    decrease, an iteration limit; :data:`SETTLED`), the motion is proved, and later starts did not
    do better. A certified motion from a solver that left the bounds on ``zeta``, reported
    infeasibility or failed is kept, and returned only if no later start settles. On
    the seed-71 robot audit, three scenes went on for 10 s after a certified relaxed result at
    0.3-0.9 s, and every later start ended relaxed at the same proved bound; on 216 generated
    point scenes (seed 5) four started relaxed, and the two where a later start converged at the
    rate asked found a larger perturbation (cost 12925 and 2432 against 2246 and 2277). On 432
    generated point scenes (``bench_suite.py`` seeds 0, 7, 13 and 21) the first certified result's
    solver had not converged on 7: the search then went on for 0.2-3.4 s more, and the motion it
    returned (the first whose solver converged, if any) was as perturbed on 3 and more on 4 (cost
    1014 against 8.9, 2644 against 2248, 5123 against 4617, 2630 against 2584); the least
    perturbed certified motion of all the starts was the first one on 6, and 2 % below it on one.
    If none certifies, the attempt the solver converged on with the highest proved lower bound of
    ``h`` is returned (or, if it converged on none, the one with the highest bound), honestly with
    its own status.

    Parameters
    ----------
    starts : iterable of Start
    attempt : callable ``(Start) -> Result``
    t_start : float
        ``time.perf_counter()`` when solving began (after building): ``solve_s`` is all the time
        since then (every start, and making the guesses) but the certificates'.
    deadline : float
        ``time.perf_counter()`` after which no further start is tried; ``limit`` the time limit it
        stands for (seconds). If it stops the search before a motion is certified, or a start ran
        out of time (:data:`Outcome.TIME_LIMIT`) and none certified, the result is
        ``solver_failed`` and its message says that the time limit was reached.

    Returns
    -------
    Result
        With ``solver['starts']`` (tried), ``solver['start_used']``, ``solver['iterations']``
        (over all starts) and timing over all starts.
    """
    results, out_of_time = [], False
    starts = iter(starts)
    while True:
        # before the next start is made: making one can take long (an arm's detours, 0.2 s)
        if results and time.perf_counter() >= deadline:
            out_of_time = True
            break
        start = next(starts, None)
        if start is None:
            break
        result = attempt(start)
        result.solver["start_used"] = start.label
        results.append(result)
        if settled(result):
            break
    certified = [r for r in results if r.certified]
    used = next((r for r in certified if settled(r)), certified[0] if certified else None)
    if used is None:
        used = max(results, key=lambda r: (r.solver["success"], r.certificate.lower_bound))
        if out_of_time or any(r.solver["status"] == Outcome.TIME_LIMIT.value for r in results):
            ran_out_of_time(used, limit, len(results))
    used.timing["certify_s"] = sum(r.timing["certify_s"] for r in results)
    used.timing["solve_s"] = time.perf_counter() - t_start - used.timing["certify_s"]
    used.timing["total_s"] = used.timing["build_s"] + used.timing["solve_s"] + used.timing["certify_s"]
    used.solver.update(iterations=sum(r.solver["iterations"] for r in results), starts=len(results))
    return used


def ran_out_of_time(result, limit, starts):
    """Mark ``result``, the best of ``starts`` attempts none of which certified, as ended by the
    time limit of ``limit`` seconds: ``solver_failed``, a message that says so, and the solver's
    status the time limit's."""
    result.status = "solver_failed"
    result.message = (
        f"{time_limit_status(limit).message} after {starts} start(s) "
        f"without a certified motion; the best attempt: {result.message}"
    )
    result.solver.update(time_limit_status(limit).record())  # the run ended by its limit


SETTLED = frozenset(o.value for o in (Outcome.SUCCESS, Outcome.RELAXED, Outcome.ITERATION_LIMIT))
"""Solver outcomes whose certified motion ends the search (:func:`settled`): converged, at the
barrier rate asked or relaxed, or stopped at its iteration budget or by its stalled line searches
near a solution. Not a step that left the bounds on ``zeta`` (a perturbation at that bound), a
report of infeasibility or another failure: a certified motion from those is kept in case a later
start settles."""


def settled(result):
    """Whether ``result`` is certified and its solver's outcome is one of :data:`SETTLED`."""
    return result.certified and result.solver["status"] in SETTLED


def _smooth_window(t, t_a, t_b, ramp):
    """1 on ``[t_a, t_b]``, 0 beyond ``ramp`` outside it, smooth (sin^2) in between; shape (n,)."""
    w = np.zeros_like(t)
    w[(t >= t_a) & (t <= t_b)] = 1.0
    up = (t > t_a - ramp) & (t < t_a)
    down = (t > t_b) & (t < t_b + ramp)
    w[up] = np.sin(0.5 * np.pi * (t[up] - (t_a - ramp)) / ramp) ** 2
    w[down] = np.cos(0.5 * np.pi * (t[down] - t_b) / ramp) ** 2
    return w


def _perpendicular_directions(v, grad):
    """Unit directions perpendicular to ``v`` (d,): the projected ``grad`` first, then +-basis."""
    d = v.size
    vn = v / max(np.sqrt(v @ v), 1e-12)  # np.linalg.norm's formula, without its checks
    basis = np.linalg.svd(np.eye(d) - np.outer(vn, vn))[0][:, : d - 1]
    dirs = []
    g = grad - (grad @ vn) * vn
    g_norm = np.sqrt(g @ g)
    if g_norm > 1e-9:
        dirs.append(g / g_norm)
    for k in range(d - 1):
        dirs += [basis[:, k], -basis[:, k]]
    return dirs


class _Violation(NamedTuple):
    """Where the nominal motion violates the tightened safe set the most: the nominal position
    and velocity (n, d), the grid index of the worst violation, the first and last index of the
    violated stretch around it, and the gradient of ``h`` there (d,)."""

    y: np.ndarray
    v: np.ndarray
    worst: int
    first: int
    last: int
    grad: np.ndarray


def _worst_violation(problem, responses, nominal=None, h=None):
    """The :class:`_Violation` of the nominal motion, ``None`` if it does not violate the
    tightened safe set (the gradient by central differences: only a direction is needed).
    ``nominal`` is the nominal motion on the grid of ``responses``, and ``h`` its ``h`` there,
    if already at hand (a whole arm's ``h`` on the grid takes tens of milliseconds). Given both,
    the answer is kept (:data:`_VIOLATIONS`, by the identity of the arguments, which it holds):
    :func:`path_is_blocked` and :func:`initial_guesses` ask it of the same task."""
    if nominal is None or h is None:
        return _violation(problem, responses, nominal, h)
    held_args = (problem, responses, nominal, h)
    key = tuple(map(id, held_args))
    held = _VIOLATIONS.get(key, lambda: (*held_args, _violation(*held_args)))
    return held[-1]


def _violation(problem, responses, nominal, h):
    dmp, safe = problem.dmp, problem.safe_set
    R = responses
    y_nom, v_nom, _ = R.motion(dmp.y0, dmp.goal, dmp.weights) if nominal is None else nominal
    h = safe.h(y_nom, R.t) if h is None else h
    bad = h < 2 * problem.delta
    if not bad.any():
        return None
    j = int(np.argmin(h))
    # the violated stretch around j: from after the last sample before it that is not violated
    # to before the first one after it
    good_before, good_after = np.flatnonzero(~bad[:j]), np.flatnonzero(~bad[j + 1 :])
    a_idx = int(good_before[-1]) + 1 if len(good_before) else 0
    b_idx = j + int(good_after[0]) if len(good_after) else len(h) - 1
    e = 1e-6 * problem.scale
    steps = np.concatenate([np.eye(dmp.n_dims), -np.eye(dmp.n_dims)]) * e
    h_steps = safe.h(y_nom[j] + steps, R.t[j]).reshape(2, -1)
    grad = (h_steps[0] - h_steps[1]) / (2 * e)
    return _Violation(y_nom, v_nom, j, a_idx, b_idx, grad)


def path_is_blocked(problem, responses, nominal=None, h=None):
    """True if an obstacle blocks the nominal path: where the nominal motion violates the safe set
    the most, ``h`` increases mostly along the motion (a wall across it, or a ball hit near its
    centre) rather than sideways. A local solver started from the nominal motion then pushes it
    back and forth along the path instead of around the obstacle, so detours should go first."""
    worst = _worst_violation(problem, responses, nominal, h)
    if worst is None:
        return False
    v_j = worst.v[worst.worst]
    v, g = np.linalg.norm(v_j), np.linalg.norm(worst.grad)
    if v < 1e-12 or g < 1e-12:
        return True
    return abs(worst.grad @ v_j) / (v * g) > BLOCKING_COSINE


def _turned(directions):
    """The first of the unit ``directions`` (k, d) turned 45 degrees towards each of the others
    (the one opposite it left out), unit rows (<= k - 1, d). A stretch under a ceiling and into a
    ball clears neither downwards (into the ball) nor sideways (still above the ceiling), but
    both at once: a generated thin workspace with a ball on the path, which collocation certified
    and the exact method had no detour for. Fewer than two directions (a motion in one
    coordinate has none perpendicular to it) turn into none."""
    if len(directions) < 2:
        return directions[:0]
    sums = directions[0] + directions[1:]
    norms = np.linalg.norm(sums, axis=1)
    keep = norms > 1e-9
    return sums[keep] / norms[keep, None]


def _smallest_clearings(safe, y, t, directions, amplitudes, level):
    """For each of the ``directions`` (k, d), the smallest of the increasing ``amplitudes`` for
    which ``h(y + a u, t) >= level`` on the whole stretch ``y`` (n, d) at times ``t`` (n,), or
    ``None``; list of k.

    Every amplitude is first tried on a few points (:data:`CLEARING_STRIDE`; one that fails
    there fails); then the smallest one left of every direction is checked on the whole stretch,
    screened (:func:`~cdmp.screen.screen`, the stretches of all directions one after the other:
    its bounds hold between any two points), and the next one left where it fails. The answer is
    that of ``h`` at every point, with few evaluations and few calls of ``h`` (an arm's costs
    1-2 ms a call and about 10 us a point)."""
    k, d = directions.shape
    stride, L = first_stride(safe), float(safe.lipschitz)
    rows = slice(None, None, CLEARING_STRIDE * stride)
    shifts = directions[:, None, :] * amplitudes[None, :, None]  # (k, m, d)
    first = (y[rows][None, None] + shifts[:, :, None, :]).reshape(-1, d)
    h_first = safe.h(first, np.tile(t[rows], k * len(amplitudes))).reshape(k, len(amplitudes), -1)
    left = h_first.min(axis=2) >= level
    found = [None] * k
    while True:
        tried = [(i, int(np.argmax(left[i]))) for i in range(k) if found[i] is None and left[i].any()]
        if not tried:
            return found
        points = np.concatenate([y + shifts[i, j] for i, j in tried])
        lower = screen(
            safe.h,
            points,
            np.tile(t, len(tried)),
            L,
            safe.speed,
            level=level,
            stride=stride,
            groups=len(tried),
        ).lower
        for (i, j), clear in zip(tried, lower.reshape(len(tried), -1).min(axis=1) >= level):
            if clear:
                found[i] = amplitudes[j]
            left[i, j] = False


def _gram(responses):
    """``A^T A`` of the sensitivities ``A = Phi`` (n_basis, n_basis), regularised by ``1e-9`` of
    its mean diagonal, kept (:data:`_GRAMS`): a planner's detours fit every direction with it,
    and its product over the whole grid cost as much as the rest of a fit."""

    def make():
        A = responses.Phi
        AtA = A.T @ A
        AtA += 1e-9 * np.trace(AtA) / A.shape[1] * np.eye(A.shape[1])
        return responses, AtA

    return _GRAMS.get(id(responses), make)[1]


def initial_guesses(problem, responses, max_detours=6, nominal=None, h=None):
    """Initial guesses for ``zeta``: zero (the nominal motion), then detours, each made only when
    the one before has been taken (a solve usually needs the first one or two).

    Parameters
    ----------
    problem : Problem
    responses : Responses
        Sensitivities on a grid covering ``[0, t_end]``.
    max_detours : int
    nominal : tuple of array, shape (n, d), optional
        The nominal motion on that grid (position, velocity, acceleration), if already at hand.
    h : array, shape (n,), optional
        Its ``h`` there, if already at hand.

    Yields
    ------
    array, shape (n_basis, d)
        The first is zero. Detours exist only if the nominal motion violates the tightened safe
        set; each displaces the nominal motion, around its worst violation, by ``a u b(t)``: ``u``
        perpendicular to the motion, ``a`` the smallest amplitude on a grid that clears the
        violated stretch, ``b`` a smooth window over that stretch; ``zeta`` is its least-squares
        fit through the sensitivities. They come in the order of ``a``, smallest first. If no
        ``u`` clears, the first (the gradient's) turned towards each of the others is tried
        (:func:`_turned`).
    """
    dmp, safe = problem.dmp, problem.safe_set
    R = responses
    yield np.zeros_like(dmp.weights)
    worst = _worst_violation(problem, R, nominal, h)
    if worst is None:
        return
    y_nom, v_nom, j, a_idx, b_idx, grad = worst
    window = slice(a_idx, b_idx + 1)
    amplitudes = problem.scale * _AMPLITUDES

    def clearing(directions):
        if not len(directions):  # none turned: the only ones were opposite each other
            return []
        found = _smallest_clearings(
            safe, y_nom[window], R.t[window], directions, amplitudes, 4 * problem.delta
        )
        return [(a, u) for a, u in zip(found, directions) if a is not None]

    directions = np.asarray(_perpendicular_directions(v_nom[j], grad))
    # none clears alone: the first turned 45 degrees towards each of the others
    candidates = clearing(directions) or clearing(_turned(directions))
    if not candidates:
        return
    ramp = max(0.1 * dmp.tau, 0.5 * (R.t[b_idx] - R.t[a_idx]))
    b = _smooth_window(R.t, R.t[a_idx], R.t[b_idx], ramp)
    fit = np.linalg.solve(_gram(R), R.Phi.T @ b)  # the fit of b(t) a u is (A^T A)^-1 A^T b times a u
    for a, u in sorted(candidates, key=lambda c: c[0])[:max_detours]:
        yield -np.outer(fit, 1.2 * a * u)
