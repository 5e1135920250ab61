"""The exact method's NLPs: the constraints at one point and at one target as CasADi functions,
and NLPs with room for a number of constraint points, built on first use and kept."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from ..._cache import RecentCache, cached_functions, compile_later, compiled, planned_before
from ...problem import ViaPoint
from .._status import Outcome, SolverStatus, status_of
from ._oracle import _Oracle, differentiated

_TIGHT = 0.995
"""Factor on the deviation bound, the limits and the target tolerances where the NLP imposes them:
the dense check and :meth:`Problem.violations` accept them up to the bound itself."""
_SHARED = RecentCache(8)
"""The :class:`_Terms` of each problem structure (:func:`structure_key`) and term set, shared by
the planners of a thread: a new planner of a known structure builds nothing."""
_SERIALIZED = RecentCache(32)
"""An arm's point function of a term set and its serialized form (the key of its :class:`_Terms`),
by the problem structure, the robot object (kept alive by the key, so that no other robot takes
its ``id``) and the term indices: building and serializing them took 8 ms of every new planner's
build on a Gen3."""
ZETA_BOUND = 20.0
"""Bound on every entry of ``zeta``, in units of :func:`zeta_unit`: solutions of the experiments
stay below 1, and without a bound a start whose linearisation is poor (the nominal motion through
a thin wall) can jump to perturbations a million times larger."""
TOL_DU = 1e-5
"""SQP's tolerance on the gradient of the Lagrangian, in units of :func:`zeta_unit`: tighter only
refines ``zeta`` in digits that no bound or certificate sees."""
TERM_REACH = 0.05
"""Clearance (metres) within which a robot arm's world sphere or self pair is imposed by the NLP
(:class:`NLPs`). On a Gen3 reach past a box, 8 of its 48 spheres and 3 of its 735 pairs come
within it along the nominal motion."""
LIMIT_REACH = 0.5
"""Relative margin (``1 - |v_j| / b_j``) below which a per-joint speed or acceleration bound is
imposed at a constraint point (:class:`NLPs`): the bounds are linear in ``zeta``, and on a Gen3
wall hop 28 of the 30 constraints of every point were such bounds, most of them far from binding,
and each one a row of every QP."""
TERM_STRIDE = 10
"""Grid times between the samples on which :class:`NLPs` looks for terms coming near: the reach
is wide, and the dense check of every time takes every term anyway."""
KEPT_NLPS = 8
"""NLPs (one per capacity, :func:`capacity`) a planner keeps, so that each solve uses the one
sized for its points without building it again."""
NLP_SOLVERS = {
    "sqpmethod": (
        "sqpmethod",
        {
            "qpsol": "daqp",
            "qpsol_options": {"error_on_fail": False},
            "max_iter_ls": 20,
            "max_iter": 25,
            "print_time": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "error_on_fail": False,
        },
        {},
    ),
    "ipopt": (
        "ipopt",
        {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.tol": 1e-8,
            "ipopt.max_iter": 100,
            "ipopt.mumps_pivot_order": 0,
        },
        {
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-8,
            "ipopt.warm_start_mult_bound_push": 1e-8,
            "ipopt.mu_init": 1e-6,
        },
    ),
}
"""NLP solvers the exact method can use: name -> (CasADi plugin, options, extra warm-start options)."""
LEFT_BOX = SolverStatus(Outcome.LEFT_BOX, "an SQP step left the bounds on zeta (its QP was infeasible)")
CYCLES = SolverStatus(Outcome.ITERATION_LIMIT, "the SQP's iterates cycle")
STALLED = SolverStatus(Outcome.ITERATION_LIMIT, "the SQP's line searches found no decrease")
"""What the iteration callback's stop means unless time ran out: :class:`_Oracle` stops SQP once an
iterate leaves the box, once the iterates cycle, or once its line searches fail repeatedly."""


def point_function(problem, h_function=None):
    """Constraints at one time, all in the form ``c >= 0``: ``(u, t, gamma, delta, p) -> c`` with
    ``u = (y, y_nominal - y, dy/dt, d2y/dt2)`` (4 d,). Bounds enter relative to themselves
    (``1 - |v|^2 / b^2``), so that the NLP solver's absolute feasibility tolerance means the
    same for every unit and size. ``delta`` is an input: each task derives its own. ``h_function``
    is the safe set's CasADi function to impose (default: its own, every term). Per-axis bounds
    are not here: they are linear in ``zeta``, and :class:`NLPs` imposes them row by row
    (:func:`axis_margins`) where they may bind."""
    pr = problem
    d = pr.dmp.n_dims
    u = ca.SX.sym("u", 4 * d)
    y, dy, v, a = (u[k * d : (k + 1) * d] for k in range(4))
    t, gamma, delta = ca.SX.sym("t"), ca.SX.sym("gamma"), ca.SX.sym("delta")
    p = ca.SX.sym("p", len(pr.safe_set.params()))
    h, dh_dx, dh_dt = (h_function or pr.safe_set.casadi_function())(y, t, p)
    c = [h - delta, ca.dot(dh_dx, v) + dh_dt + gamma * (h - delta)]
    if pr.epsilon is not None:
        c.append(1 - ca.sumsqr(dy) / (_TIGHT * pr.epsilon) ** 2)
    for bound, vec in ((pr.limits.max_speed, v), (pr.limits.max_acceleration, a)):
        if bound is None:
            continue
        if bound.size == 1:
            c.append(1 - ca.sumsqr(vec) / float(_TIGHT * bound[0]) ** 2)
    return ca.Function("point", [u, t, gamma, delta, p], [ca.vertcat(*c)])


def axis_bounds(problem):
    """The per-axis speed and acceleration bounds as imposed (:data:`_TIGHT`): ``(order, b)``,
    ``order`` 1 for the speed and 2 for the acceleration, ``b`` (d,)."""
    limits = problem.limits
    return [
        (order, _TIGHT * bound)
        for order, bound in ((1, limits.max_speed), (2, limits.max_acceleration))
        if bound is not None and bound.size > 1
    ]


def axis_margins(vec, b, sign):
    """The constraint ``1 - sign vec / b >= 0`` of a per-axis bound ``b`` (d,) on a velocity or
    acceleration ``vec`` (n, d), relative to the bound like :func:`point_function`'s; (n, d)."""
    return 1 - sign * vec / b


def target_function(d):
    """Pass within a tolerance of a point: ``(y, q = (point, tolerance)) -> c``, relative to the
    tolerance (in metres squared, a goal tolerance of 0.5 mm fell below the solver's
    feasibility tolerance of 1e-6, and the motion ended 1 mm from the goal)."""
    y, q = ca.SX.sym("y", d), ca.SX.sym("q", d + 1)
    return ca.Function("target", [y, q], [1 - ca.sumsqr(y - q[:d]) / q[d] ** 2])


_CODE = ("shapes.py", "safe_set.py", "solvers/exact/_nlp.py", "solvers/exact/_oracle.py")
"""The modules that make the point function and its derivatives (their cache key on disk)."""
_KNOWN = RecentCache(16)
"""The point and target functions' derivatives read or made by this process, by their key on disk
(:func:`_known`)."""
POINT_NAMES = ("point_0", "point_1", "point_2")
"""The names of the :func:`differentiated` functions of :func:`point_function`."""
DERIVE = "cdmp.solvers.exact._oracle:differentiated"
"""What a compiler's process makes of a point function (:func:`~cdmp._cache.compile_later`)."""


def point_key(problem):
    """What :func:`point_function` is made of besides its inputs: the safe set's structure, the
    dimension, the deviation bound and the limits."""
    pr, lim = problem, problem.limits
    bounds = tuple(None if b is None else b.tobytes() for b in (lim.max_speed, lim.max_acceleration))
    return (type(pr.safe_set).__name__, pr.safe_set.structure(), pr.dmp.n_dims, pr.epsilon, bounds)


def structure_key(problem):
    """What the NLPs and their solvers are made of besides their inputs: :func:`point_key`, the
    number of unknowns and targets, and the unit of ``zeta``."""
    pr = problem
    return (point_key(pr), pr.dmp.n_basis, len(pr.via_points), zeta_unit(pr))


def _known(key, build):
    """The :func:`differentiated` functions of the function ``build()`` makes, read from the cache
    on disk under ``key`` (bytes) when a process made them before, else made and stored there;
    once per process. Only the derived ones are stored: the function itself would be read back
    only to be serialized again as their key in memory (a quarter of the reading)."""
    return _KNOWN.get(key, lambda: tuple(cached_functions(key, lambda: differentiated(build()), _CODE)))


def known_target_function(d):
    """The :func:`differentiated` functions of :func:`target_function`, like
    :func:`known_point_function`."""
    return _known(f"target {d}".encode(), lambda: target_function(d))


def known_point_function(problem):
    """The :func:`differentiated` functions of the :func:`point_function` of a problem's whole
    safe set, read from the cache on disk when a process made them for the same
    :func:`point_key` before (in a new process, building and differentiating them took most of
    the NLP's build)."""
    return _known(repr(point_key(problem)).encode(), lambda: point_function(problem))


def targets(problem):
    """Points the motion must pass within a tolerance: the via points, and the goal at ``t_end``,
    where the certificate checks it (with large perturbations, slow gains or large weights the DMP
    need not have settled by ``t_end`` on its own). Both are imposed :data:`_TIGHT`, like the other
    bounds (half the tolerance made a noisy demonstration that ends 7 mm from its goal at
    ``t_end`` infeasible, with 5 mm allowed)."""
    goal = ViaPoint(t=problem.t_end, point=problem.dmp.goal, tolerance=problem.goal_tol)
    return list(problem.via_points) + [goal]


class Target(NamedTuple):
    """A target's data for the NLP: the nominal position there (d,), the sensitivity row
    (n_basis,) and ``(point, tolerance)`` (d + 1,)."""

    y_nominal: np.ndarray
    phi: np.ndarray
    spec: np.ndarray


def capacity(n_points):
    """Slots of the NLP for ``n_points``, rounded up to a multiple of 8: unused slots cost every
    evaluation and every QP, and IPOPT keeps their rows in its KKT system, so a solve should not
    run in a much larger NLP than its points need; the rounding lets nearby sizes share one."""
    return 8 * int(np.ceil(n_points / 8))


def zeta_unit(problem):
    """The natural unit of ``zeta``: ``alpha_z beta_z`` times the motion size (the forcing that
    holds the motion that far from its goal), or the largest weight if that is larger (a noisy
    demonstration's weights are 100 times larger, and cancelling them is a valid perturbation)."""
    dmp = problem.dmp
    return max(dmp.alpha_z * dmp.beta_z * problem.scale, float(np.abs(dmp.weights).max()))


class _Terms:
    """The point function's :func:`differentiated` functions of one term set (a safe set's
    structure, or the terms of an arm imposed) and the NLPs built on them, by capacity (the
    :data:`KEPT_NLPS` last used).

    An arm's functions are CasADi's, evaluated by its virtual machine, until a compiled library of
    them exists (:func:`~cdmp._cache.compiled`): loaded when the term set is made if a process
    compiled it before, else compiled in the background once a second plan uses the term set (a
    planner that re-plans, a new one of a known structure, or one in a later process:
    :func:`~cdmp._cache.planned_before`), and taken by the first plan after the library is done.
    The NLPs are then built on the compiled functions. A point's functions are never compiled:
    its warm plans were no faster measurably (wall hop 3.3 against 3.4 ms, sphere 4.4 against
    4.9 ms a re-plan, within the machine's noise), and looking for a library cost every new
    process 0.1-0.5 ms.

    Parameters
    ----------
    make : callable
        ``make() -> (value, first, second)``, the functions (when not compiled).
    serialized : str, optional
        An arm's point function serialized, which they are derived from (:data:`DERIVE`): the key
        of their library, and what its compiler gets. ``None``: never compiled.
    """

    def __init__(self, make, serialized=None):
        self.plans, self.built, self._plan = 0, RecentCache(KEPT_NLPS), None
        self.name = None if serialized is None else serialized.encode()
        self.point = None if self.name is None else compiled(self.name, POINT_NAMES, _CODE)
        self.native = self.point is not None
        """Whether :attr:`point` are the compiled functions."""
        if not self.native:
            self.point = make()

    def used(self, plan):
        """Count the plan ``plan`` (a token, one per plan) if it is a new one; whether the
        functions were just replaced by their compiled form (the NLPs built on the others are
        dropped)."""
        if plan is None or plan is self._plan:
            return False
        self.plans, self._plan = self.plans + 1, plan
        if self.native or self.name is None:
            return False
        fast = compiled(self.name, POINT_NAMES, _CODE)
        if fast is None:
            if self.plans >= 2 or planned_before(self.name, _CODE):
                compile_later(self.name, self.name.decode(), DERIVE, _CODE)
            return False
        self.point, self.native, self.built = fast, True, RecentCache(KEPT_NLPS)
        return True


@dataclass
class _Built:
    """One NLP: its oracle (the callbacks), the CasADi problem and its solvers by (name, warm)."""

    oracle: _Oracle
    nlp: dict
    solvers: dict


class NLPs:
    """The NLPs of one problem structure, one per capacity (the :data:`KEPT_NLPS` last used),
    and the one in use.

    The NLP of a robot arm's safe set (:class:`~cdmp.joint_safe_set.JointSafeSet`) imposes the
    terms that can be active only (an exchange on terms, beside the one on points): the world
    spheres and self pairs within :data:`TERM_REACH` of contact along the nominal motion, and
    those that come within it along a later solution (:meth:`widen`). The dense checks and the
    certificate keep every term.

    Parameters
    ----------
    problem : Problem
        The structure (dimension, safe-set shapes, which bounds are asked).
    nlp_solvers : tuple of str
        Names from :data:`NLP_SOLVERS`; the first one's solver is made with each NLP.
    responses : Responses, optional
        Sensitivities on the dense grid: the terms near the nominal motion there are imposed
        from the start.
    """

    def __init__(self, problem, nlp_solvers, responses=None):
        self.problem, self.nlp_solvers = problem, nlp_solvers
        self._axis_bounds = axis_bounds(problem)
        self.rows = {}
        """Per-axis bounds imposed, as keys ``(grid index, bound, axis, sign)`` in the order imposed
        (:meth:`impose_limits`); cleared by :meth:`reset_limits`."""
        self.kept = None
        """World spheres and self pairs imposed (``kept`` of ``casadi_function``), or ``None``:
        every term (a safe set without terms to choose)."""
        if hasattr(problem.safe_set, "terms_near") and responses is not None:
            dmp, rows = problem.dmp, slice(None, None, TERM_STRIDE)
            y = responses.motion(dmp.y0, dmp.goal, dmp.weights, rows=rows)[0]
            self.kept = problem.safe_set.terms_near(y, responses.t[rows], TERM_REACH)
        self._target = known_target_function(problem.dmp.n_dims)
        self.capacity, self.row_capacity, self.oracle, self._current = 0, 0, None, None
        self._plan = None  # the token of the plan in progress (:meth:`planned`)
        self._impose(self.kept)
        self.deadline, self.time_out = np.inf, None
        """``time.perf_counter()`` at which the solve in progress stops, and how a run it stops ends."""

    def _impose(self, kept):
        # the point function's :func:`differentiated` functions and the NLPs by capacity, made
        # once per term set (differentiating or serializing a Gen3's for each size took 5 ms a
        # time) and shared within a thread (an NLP holds the data of the solve in progress): a
        # new planner of a known structure builds nothing. An arm's terms imposed change from
        # task to task, so its functions are known by their serialized form, not the structure;
        # that form is found once per robot and term set (:data:`_SERIALIZED`)
        problem, fun = self.problem, None
        key = (threading.get_ident(), structure_key(problem))
        if kept is not None:

            def serialized():
                made = point_function(problem, problem.safe_set.casadi_function(kept))
                return made, made.serialize()

            indices = tuple(np.asarray(k, dtype=np.int64).tobytes() for k in kept)
            fun, text = _SERIALIZED.get(key + (problem.safe_set.robot, indices), serialized)
            key += (text,)

        def make():
            if fun is None:
                return _Terms(lambda: known_point_function(problem))
            return _Terms(lambda: differentiated(fun, serialized=key[-1]), key[-1])

        self._terms = _SHARED.get(key, make)
        self._terms.used(self._plan)
        self.n_c = self._terms.point[0].size1_out(0)

    def planned(self):
        """A plan begins: the term set imposed, and each one imposed later in the plan, counts
        it (:meth:`_Terms.used`); the NLP in use is built again if its functions were just
        replaced by their compiled form. Whether it was."""
        self._plan = object()
        rebuilt = self._terms.used(self._plan) and self.oracle is not None
        if rebuilt:
            self.use(self.capacity)
        return rebuilt

    def widen(self, task, Z, idx):
        """Impose, besides the terms and bounds imposed, the terms within :data:`TERM_REACH`
        along the motion with weights ``w - Z`` (on every :data:`TERM_STRIDE`-th grid time of
        ``task``) and the per-axis bounds within :data:`LIMIT_REACH` at the grid indices ``idx``
        (:meth:`impose_limits`); whether the NLP must be solved again with them: if any term
        was added, or a bound that the motion breaks. A motion that meets the new bounds solves
        the NLP with them too (it solved one with fewer constraints), and they stay imposed. The
        NLP in use is rebuilt with new terms (its number of points stays)."""
        before = len(self.rows)
        self.impose_limits(task, idx, Z)
        c0, A = self._row_data(task, list(self.rows)[before:])
        grown = bool(np.any(c0 + A @ Z.ravel(order="F") < 0))
        if self.kept is not None:
            R, rows = task.R, slice(None, None, TERM_STRIDE)
            y = task.nominal[0][rows] - R.Phi[rows] @ Z
            near = task.problem.safe_set.terms_near(y, R.t[rows], TERM_REACH)
            # the union, sorted (not np.union1d: its first call imports numpy.ma, 20 ms of a plan)
            kept = tuple(
                np.array(sorted(set(np.asarray(k).tolist()) | set(np.asarray(n).tolist())), dtype=int)
                for k, n in zip(self.kept, near)
            )
            if any(len(g) > len(k) for g, k in zip(kept, self.kept)):
                self.kept = kept
                self._impose(kept)
                grown = True
        if grown:
            self.use(self.capacity)
        return grown

    def reset_limits(self, keys=()):
        """Impose the per-axis bounds ``keys`` only (keys of :attr:`rows`, in that order; none:
        a new start chooses its own)."""
        self.rows = dict.fromkeys(keys)

    def impose_limits(self, task, idx, Z, reach=LIMIT_REACH):
        """Impose the per-axis bounds at the grid indices ``idx`` whose margin
        (:func:`axis_margins`) along the motion with weights ``w - Z`` is below ``reach``; whether
        any was not imposed yet. A bound far from binding cannot be active at the solution of
        the NLP, and :meth:`widen` adds those that its solution brings near."""
        idx, before = np.asarray(idx, dtype=int), len(self.rows)
        R = task.R
        for k, (order, b) in enumerate(self._axis_bounds):
            S = (R.dPhi, R.ddPhi)[order - 1]
            vec = task.nominal[order][idx] - S[idx] @ Z
            for sign in (1, -1):
                points, axes = np.nonzero(axis_margins(vec, b, sign) < reach)
                self.rows.update(
                    dict.fromkeys(
                        zip(idx[points].tolist(), [k] * len(axes), axes.tolist(), [sign] * len(axes))
                    )
                )
        return len(self.rows) > before

    def _fit_rows(self, lam, n_g):
        """The multipliers ``lam`` of a solve at the same points, the NLP in use having ``n_g``
        constraints: the same but for the per-axis rows, the first of which are the rows of
        ``lam`` (bounds imposed since then start at zero). Their count rounds up to the NLP's
        (:func:`capacity`), so a bound more or less often changes it: a Gen3 re-plan from its
        previous solution then started SQP without multipliers, whose first step from that very
        solution no line search could shorten to a decrease (1.0 s at 2 gamma instead of 0
        iterations)."""
        head = n_g - self.row_capacity  # the points' and the targets' constraints
        out = np.zeros(n_g)
        out[:head] = lam[:head]
        rows = lam[head : head + self.row_capacity]
        out[head : head + rows.size] = rows
        return out

    def _row_data(self, task, keys=None):
        """The per-axis bounds ``keys`` (default: every one imposed, padded to ``row_capacity``
        with zero rows) as ``c0 + A vec(zeta) >= 0``: ``c0`` (n_rows,) and ``A`` (n_rows,
        n_basis d)."""
        nb, d = self.problem.dmp.n_basis, self.problem.dmp.n_dims
        keys, n_rows = (list(self.rows), self.row_capacity) if keys is None else (keys, len(keys))
        c0, A = np.zeros(n_rows), np.zeros((n_rows, nb * d))
        if keys:
            i, k, j, sign = np.array(keys).T
            R, r = task.R, np.arange(len(i))
            for kk, (order, b) in enumerate(self._axis_bounds):
                m = r[k == kk]
                S = (R.dPhi, R.ddPhi)[order - 1][i[m]]
                c0[m] = axis_margins(task.nominal[order][i[m], j[m]], b[j[m]], sign[m])
                # d/dzeta of -sign (vec_nominal - S zeta_j) / b_j, in the columns of zeta's axis j
                cols = j[m, None] * nb + np.arange(nb)
                A[m[:, None], cols] = (sign[m] / b[j[m]])[:, None] * S
        return c0, A

    def use(self, slots):
        """Switch to the NLP with room for ``slots`` constraint points and the per-axis bounds
        imposed (unused slots and rows get infinite bounds), built on first use. Its functions
        are :class:`_Oracle` callbacks, so building takes no symbolic differentiation and the
        point data change without a rebuild."""
        rows = capacity(len(self.rows))
        self._current = self._terms.built.get((slots, rows), lambda: self._build(slots, rows))
        self.oracle = self._current.oracle
        self.solver(self.nlp_solvers[0], warm=False)
        self.capacity, self.row_capacity = slots, rows

    def _build(self, capacity, n_rows):
        dmp = self.problem.dmp
        oracle = _Oracle(
            self._terms.point,
            self._target,
            dmp.n_basis,
            dmp.n_dims,
            capacity,
            len(targets(self.problem)),
            n_rows,
        )
        z = ca.MX.sym("z", dmp.n_basis * dmp.n_dims)
        return _Built(oracle, {"x": z, "f": ca.sumsqr(z), "g": oracle.g(z)}, {})

    def solver(self, name, warm):
        """The CasADi solver ``name`` for the NLP in use, made on first use."""
        built = self._current
        if (name, warm) not in built.solvers:
            plugin, cold, warm_options = NLP_SOLVERS[name]
            options = dict(cold, **warm_options) if warm else dict(cold)
            # the iteration callback stops either solver when time runs out: CasADi has no time
            # limit for sqpmethod, and IPOPT's max_wall_time is fixed when the solver is built
            options.update(
                built.oracle.functions(plugin), no_nlp_grad=True, iteration_callback=built.oracle.stop
            )
            if plugin == "sqpmethod":  # its dual tolerance is absolute: scaled to zeta's size
                options["tol_du"] = TOL_DU * zeta_unit(self.problem)
            built.solvers[name, warm] = ca.nlpsol(f"cdmp_{name}", plugin, built.nlp, options)
        return built.solvers[name, warm]

    def set_points(self, task, idx, gamma):
        """Give the NLP in use the data of the constraint points ``idx`` (grid indices) of
        ``task`` (a :class:`~._exchange.Task`), its unused slots padded with the first of them."""
        pad = np.concatenate([idx, np.full(self.capacity - len(idx), idx[0])])
        R = task.R
        self.oracle.set_data(
            t=R.t[pad],
            nominal=[m[pad] for m in task.nominal],
            sens=[S[pad] for S in (R.Phi, R.dPhi, R.ddPhi)],
            gamma=gamma,
            delta=task.problem.delta,
            p=task.problem.safe_set.params(),
            targets=task.targets,
            n_points=len(idx),
            rows=self._row_data(task),
        )

    def solve(self, task, active, Z0, lam0, gamma, name):
        """Solve at the constraint points ``active`` from ``Z0`` (n_basis, d) and the multipliers
        ``lam0`` (or none), with NLP solver ``name``. ``lam0`` comes from a solve at the same
        points, whose per-axis bounds were the first of those imposed now (:meth:`impose_limits`
        appends, :meth:`reset_limits` restores a run's in their order), and is fitted to the
        rows of the NLP in use (:meth:`_fit_rows`).

        Returns
        -------
        Z : array, shape (n_basis, d)
        lam : array, shape (n_g,)
        status : SolverStatus
        iterations : int
        """
        idx = np.array(sorted(active))
        self.impose_limits(task, idx, Z0)
        if (capacity(len(active)), capacity(len(self.rows))) != (self.capacity, self.row_capacity):
            self.use(capacity(len(active)))
        self.set_points(task, idx, gamma)
        oracle = self.oracle
        lbg = np.zeros((self.capacity, self.n_c))
        lbg[len(idx) :] = -np.inf
        rows = np.zeros(self.row_capacity)
        rows[len(self.rows) :] = -np.inf
        lbg = np.concatenate([lbg.ravel(), np.zeros(oracle.n_g - lbg.size - rows.size), rows])
        bound = oracle.bound = ZETA_BOUND * zeta_unit(task.problem)
        args = {
            "x0": np.clip(Z0.ravel(order="F"), -bound, bound),
            "lbg": lbg,
            "ubg": np.inf,
            "lbx": -bound,
            "ubx": bound,
        }
        warm = lam0 is not None
        if warm:
            args["lam_g0"] = self._fit_rows(lam0, len(lbg))
        solver = self.solver(name, warm and bool(NLP_SOLVERS[name][2]))
        oracle.start(self.deadline, NLP_SOLVERS[name][1].get("max_iter_ls", np.inf))
        sol = solver(**args)
        Z = np.asarray(sol["x"]).reshape(Z0.shape, order="F")
        try:
            stats = solver.stats()
        except RuntimeError:  # CasADi leaves the status unset when sqpmethod's QP fails
            stats = {"return_status": "QP_failed"}
        lam = np.asarray(sol["lam_g"]).ravel()
        stop = {"time": self.time_out, "box": LEFT_BOX, "cycle": CYCLES, "stall": STALLED}.get(oracle.stopped)
        status = stop if oracle.stopped == "time" else status_of(stats, stop)
        return Z, lam, status, int(stats.get("iter_count", 0))
