"""The exact NLP evaluated numerically: constraints, Jacobian and Lagrangian Hessian from the point
data (see :class:`_Oracle`)."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..._cache import RecentCache
from .._casadi import _Buffered, _Callback

HESSIAN_FLOOR = 0.1
"""Smallest eigenvalue of the Hessian model passed to the QP (the objective's own is 2)."""
ACTIVE_BATCH = 8
"""Most constraint points whose second derivatives one evaluation computes. The Lagrangian's
Hessian needs them only where a multiplier is nonzero, a few of the points, and they are costly
where h goes through forward kinematics (an arm's joint-space h); so there are evaluations for
every power of two up to it, and a batch is never padded (the cost is that of the points mapped,
used or not)."""

CYCLE_WINDOW = 4
"""Iterates an NLP solve remembers to see whether it cycles (:meth:`_Oracle._cycles`)."""
CYCLE_TOL = 1e-3
"""An iterate within this fraction of the largest step of :data:`CYCLE_WINDOW` recent ones of
an earlier iterate closes a cycle."""
STALLS = 2
"""Line searches that may run out of trials (every one of the SQP's ``max_iter_ls``) in one NLP
solve before it is stopped (:meth:`_Oracle._stop`): the step the QP proposes then decreases no
merit, and the solve drifts in steps the line search shortens to nothing until its iteration
limit."""
NEGLIGIBLE = np.finfo(float).eps ** 2
"""Entries of the points' second derivatives and of the Lagrangian's Hessian below this fraction
of the largest are set to zero (:func:`_flushed`): the smooth minimum's underflowing weights leave
entries near and below the smallest normal double, on which LAPACK's eigenvalues and BLAS's
products run several times slower, and such entries are far below the rounding of any operation
on the matrix. The constraints and their Jacobian stay as evaluated."""
_DERIVED = RecentCache(16)
"""Derivatives of point functions, by the function's serialized form: a new planner of the same
problem would differentiate its point function again."""


class _Oracle:
    """The exact NLP evaluated numerically: constraints ``g(zeta) >= 0``, their Jacobian and the
    Hessian of the Lagrangian, all exact.

    At each constraint point ``k`` the motion ``u_k`` is an affine map of ``zeta``,
    ``u_k = b_k + U_k vec(zeta)``, where ``U_k`` repeats the same signed sensitivity rows ``S_k``
    in every dimension (so products with it are taken block by block). The constraints at a
    point, and their first and second derivatives with respect to ``u_k``, come from CasADi
    functions mapped over the points; the chain rule gives the Jacobian ``dc/du U_k`` and the
    Hessian ``2 lam_f I + sum_k U_k^T (sum_i lam_ki d2c_i/du2) U_k``. Targets (via points and the
    goal) are handled the same way with ``u = y``. Linear rows ``c0 + A vec(zeta) >= 0`` (the
    per-axis bounds imposed) come last and add nothing to the Hessian. CasADi gets these as callbacks, so building
    the NLP differentiates nothing symbolically, and the point data change between solves without
    a rebuild.

    ``g`` is ordered point by point (``n_c`` constraints each, ``capacity`` points), then the
    targets, then the ``n_rows`` linear rows; ``zeta`` enters as ``vec(zeta)`` (column-major, index ``j n_basis + b``).
    """

    def __init__(self, point, target, n_basis, n_dims, capacity, n_targets, n_rows=0):
        # point, target: their functions' :func:`differentiated`
        self.nb, self.d, self.capacity, self.n_targets = n_basis, n_dims, capacity, n_targets
        self.n_c = point[0].size1_out(0)
        self.n_g = capacity * self.n_c + n_targets * target[0].size1_out(0) + n_rows
        self._rows = np.zeros(n_rows), np.zeros((n_rows, n_basis * n_dims))
        # per group (points, targets): values and first derivatives at every point, then second
        # derivatives in batches, largest first
        batches = [1 << k for k in reversed(range(min(ACTIVE_BATCH, capacity).bit_length()))]
        self._groups = [
            [_Buffered(value.map(n)), _Buffered(first.map(n)), *(_Buffered(second.map(m)) for m in sizes)]
            for (value, first, second), n, sizes in (
                (point, capacity, batches),
                (target, n_targets, [n_targets]),
            )
        ]
        # the points' values and first derivatives mapped over the points used only, by their
        # number (:meth:`_used`): the padding repeats the first point, whose results it copies
        self._point, self._by_count = point, {capacity: self._groups[0][:2]}
        self._n_points = capacity
        n = n_basis * n_dims
        # the shapes of zeta, of the (empty) parameters, of a scalar and of g, as CasADi needs them
        self._shapes = x, p, one, g = (
            ca.Sparsity.dense(n, 1),
            ca.Sparsity(0, 0),
            ca.Sparsity.dense(1, 1),
            ca.Sparsity.dense(self.n_g, 1),
        )
        self.g = _Callback("cdmp_g", [x], [g], lambda z: [self.values(z)])
        # the NLP solvers' iterations, stopped once time.perf_counter() passes the deadline, and
        # SQP's once an iterate leaves the box on zeta: sqpmethod takes the step of a QP that was
        # infeasible (DAQP does not say so) and wanders off by 1e7; and once the iterates cycle
        # (:meth:`_cycles`); and once :data:`STALLS` line searches used ``trials`` evaluations of
        # ``g`` each (the values between two iterations are the line search's trials).
        # ``stopped`` says why; :meth:`start` readies a new solve
        self.bound, self.deadline, self.stopped, self._iterates = np.inf, np.inf, None, []
        self.trials, self._tried, self._stalls = np.inf, 0, 0
        self.stop = _Callback("cdmp_stop", [x, one, g, x, g, p], [one], lambda z, *_: [float(self._stop(z))])
        self._functions = {}

    def _stop(self, z):
        if time.perf_counter() >= self.deadline:
            self.stopped = "time"
        elif not np.all(np.abs(z) <= 1.000001 * self.bound):
            self.stopped = "box"
        elif self._cycles(z):
            self.stopped = "cycle"
        self._stalls += self._tried >= self.trials
        self._tried = 0
        if self.stopped is None and self._stalls >= STALLS:
            self.stopped = "stall"
        return self.stopped is not None

    def start(self, deadline, trials=np.inf):
        """Ready the callbacks for a new NLP solve that must end by ``deadline``, by a solver whose
        line search tries ``trials`` steps at most."""
        self.deadline, self.stopped, self.trials, self._tried, self._stalls = deadline, None, trials, 0, 0
        self._iterates.clear()

    def _cycles(self, z):
        """Whether ``z`` returns to one of the last :data:`CYCLE_WINDOW` iterates but the one
        before, to within :data:`CYCLE_TOL` of every step between them: SQP's line search can fail
        on one step of every round and restart a cycle of iterates that runs to the iteration
        limit, where the continuation in ``gamma`` converges. A converging sequence does not trip
        it: it comes back to none of its iterates (which is why the tolerance is relative to the
        steps between them, not to the largest step of the window)."""
        past = self._iterates
        steps = [np.linalg.norm(b - a) for a, b in zip(past, past[1:] + [z])]
        # each earlier iterate against the smallest step on the way from it back to z
        cycles = any(np.linalg.norm(z - p) <= CYCLE_TOL * min(steps[j:]) for j, p in enumerate(past[:-1]))
        past.append(z.copy())
        del past[:-CYCLE_WINDOW]
        return cycles

    def functions(self, plugin):
        """The derivative functions the NLP solver ``plugin`` takes as options, with their
        signatures (made on first use: most plans never reach IPOPT)."""
        if plugin not in self._functions:
            n = self.nb * self.d
            x, p, one, g = self._shapes
            jac = ca.Sparsity.dense(self.n_g, n)
            if plugin == "sqpmethod":
                self._functions[plugin] = {
                    "jac_fg": _Callback(
                        "cdmp_jac_fg",
                        [x, p],
                        [one, x, g, jac],
                        lambda z, _: [z @ z, 2 * z, *self.jacobian(z)],
                    ),
                    "hess_lag": _Callback(
                        "cdmp_hess_lag",
                        [x, p, one, g],
                        [ca.Sparsity.dense(n, n)],
                        lambda z, _, lam_f, lam_g: [self.hessian(z, lam_f, lam_g).ravel()],
                    ),
                }
            else:
                cols, rows = np.nonzero(np.tril(np.ones((n, n))))  # the upper triangle, by columns
                self._functions[plugin] = {
                    "grad_f": _Callback("cdmp_grad_f", [x, p], [one, x], lambda z, _: [z @ z, 2 * z]),
                    "jac_g": _Callback("cdmp_jac_g", [x, p], [g, jac], lambda z, _: list(self.jacobian(z))),
                    "hess_lag": _Callback(
                        "cdmp_hess_lag",
                        [x, p, one, g],
                        [ca.Sparsity.upper(n)],
                        lambda z, _, lam_f, lam_g: [self.hessian(z, lam_f, lam_g, 0.0)[rows, cols]],
                    ),
                }
        return self._functions[plugin]

    def set_data(self, t, nominal, sens, gamma, delta, p, targets, n_points, rows=None):
        """Point data: times (capacity,), nominal ``y, dy/dt, d2y/dt2`` (capacity, d) each,
        sensitivities ``Phi, dPhi, ddPhi`` (capacity, n_basis) each, the ZBF rate, the
        tightening, the safe-set parameters, the targets (:class:`~._nlp.Target`), how many
        of the points are used (the rest pad), and the linear rows ``(c0 (n_rows,), A (n_rows,
        n_basis d))`` (default: none)."""
        self._n_points = n_points
        if rows is not None:
            self._rows = rows
        (y_nom, v_nom, a_nom), (Phi, dPhi, ddPhi) = nominal, sens
        # u = (y, y_nominal - y, dy/dt, d2y/dt2) at the points, y at the targets
        self._base = [
            np.hstack([y_nom, 0 * y_nom, v_nom, a_nom]),
            np.array([tg.y_nominal for tg in targets]),
        ]  # u at zeta = 0: (m, len(u))
        # u_k = base_k + S_k @ zeta per dimension: the blocks of S are signed sensitivity rows
        self._S = [
            np.stack([-Phi, Phi, -dPhi, -ddPhi], axis=1),
            -np.array([tg.phi for tg in targets])[:, None, :],
        ]  # (m, blocks, n_basis)
        self._t = t
        self._groups[0][:2] = self._used(n_points)
        for f in self._groups[0][:2]:  # the second derivatives get theirs per batch
            f.inputs[1][:] = t[:n_points]
        for f in self._groups[0]:
            f.inputs[2][:] = gamma
            f.inputs[3][:] = delta
            f.inputs[4][:] = p[:, None]
        for f in self._groups[1]:
            f.inputs[1][:] = np.array([tg.spec for tg in targets]).T

    def _evaluate(self, z, order):
        """The values (``order`` 0) or the values and Jacobians (``order`` 1) at the motion for
        ``z``, at the points used (not the padding) and the targets; per group (points,
        targets): the outputs and the group's rows of ``S``."""
        Z = z.reshape(self.nb, self.d, order="F")
        out = []
        for g, (group, base, S) in enumerate(zip(self._groups, self._base, self._S)):
            S = S[: (self._n_points, self.n_targets)[g]]
            group[order].inputs[0][:] = (base[: len(S)] + (S @ Z).reshape(len(S), -1)).T
            out.append((group[order](), S))
        return out

    def _padded(self, parts):
        """``parts`` (the points' rows of ``g`` or of its Jacobian, then the targets') with the
        padding slots' rows after the points': copies of the first point's, whose data they hold."""
        points, *rest = parts
        return [points, *[points[: self.n_c]] * (self.capacity - self._n_points), *rest]

    def _used(self, n):
        """The points' value and first-derivative functions mapped over ``n`` points, made on
        first use: a mapped evaluation costs every point it maps, and a solve's points fill up
        to 7 of its NLP's slots with padding."""
        if n not in self._by_count:
            self._by_count[n] = [_Buffered(f.map(n)) for f in self._point[:2]]
        return self._by_count[n]

    def _second_derivatives(self, z, lam_g):
        """The Hessians in ``u`` of ``lam . c`` where a multiplier is nonzero, in batches: per
        batch ``W`` (k, blocks, d, d, blocks), ``W[k, x, j, y, l] = sum_i lam_i d2c_i /
        du_(x, j) du_(y, l)`` at its point ``k``, and the points' rows of ``S`` (k, blocks, n_basis).
        Constraint points go in batches of up to :data:`ACTIVE_BATCH`, the targets all at once."""
        Z = z.reshape(self.nb, self.d, order="F")
        offset = 0
        for g, ((_, _, *seconds), base, S) in enumerate(zip(self._groups, self._base, self._S)):
            lam = lam_g[offset : offset + seconds[0].inputs[-1].shape[0] * len(S)].reshape(len(S), -1)
            offset += lam.size
            # only points with a multiplier contribute (the active ones; never the padding)
            active = np.flatnonzero(np.any(lam[: (self._n_points, self.n_targets)[g]] != 0, axis=1))
            while len(active):
                # the largest batch the points left fill, else the smallest (the targets' one)
                f = next((f for f in seconds if f.inputs[0].shape[1] <= len(active)), seconds[-1])
                k, active = active[: f.inputs[0].shape[1]], active[f.inputs[0].shape[1] :]
                f.inputs[0][:, : len(k)] = (base[k] + (S[k] @ Z).reshape(len(k), -1)).T
                if g == 0:
                    f.inputs[1][0, : len(k)] = self._t[k]
                f.inputs[-1][:] = 0.0
                f.inputs[-1][:, : len(k)] = lam[k].T
                W = _flushed(f()[0]).reshape(self.d, S.shape[1], self.d, S.shape[1], -1, order="F")
                yield W[..., : len(k)].transpose(4, 1, 0, 2, 3), S[k]

    def values(self, z):
        """``g`` at ``z = vec(zeta)``; shape (n_g,)."""
        self._tried += 1
        c0, A = self._rows
        return np.concatenate(self._padded([c.T.ravel() for (c,), _ in self._evaluate(z, 0)]) + [c0 + A @ z])

    def jacobian(self, z):
        """``g`` (n_g,) and ``dg/dz`` (n_g, n_z), the latter flattened column by column."""
        values, rows = [], []
        for (c, J), S in self._evaluate(z, 1):
            m, blocks, nb = S.shape
            values.append(c.T.ravel())
            # dc_i/du_(x, j) at point k, as (k, (i, j), x), times S[k, x, b]: rows (k, i), columns (j, b)
            J = J.reshape(c.shape[0], self.d, blocks, m, order="F").transpose(3, 0, 1, 2)
            rows.append(np.matmul(J.reshape(m, -1, blocks), S).reshape(-1, self.d * nb))
        c0, A = self._rows
        return (
            np.concatenate(self._padded(values) + [c0 + A @ z]),
            np.vstack(self._padded(rows) + [A]).ravel(order="F"),
        )

    def hessian(self, z, lam_f, lam_g, floor=HESSIAN_FLOOR):
        """Hessian of ``lam_f |z|^2 + lam_g . g`` at ``z``, with its eigenvalues raised to at least
        ``floor`` (for a QP; IPOPT corrects the inertia itself and gets ``floor = 0``, unchanged);
        shape (n_z, n_z)."""
        d, nb = self.d, self.nb
        n = d * nb
        H, rows = np.zeros((d, nb, d, nb)), []
        # H[j b, l c] = sum_k sum_xy S[k, x, b] W[k, x, j, y, l] S[k, y, c], in two products
        for W, S in self._second_derivatives(z, lam_g):
            k, blocks = S.shape[:2]
            A = np.matmul(W.reshape(k, blocks * d * d, blocks), S)  # (k, (x, j, l), c)
            A = A.reshape(k * blocks, d * d * nb)
            rows.append(S.reshape(k * blocks, nb))
            H += (rows[-1].T @ A).reshape(nb, d, d, nb).transpose(1, 0, 2, 3)
        H = _flushed(H.reshape(n, n))
        curvature = np.linalg.norm(H)  # of the constraints: a bound of their eigenvalues
        objective = 2 * float(lam_f[0])
        H += objective * np.eye(n)
        if not floor or curvature <= objective - floor:
            return H
        # a QP needs a convex model: eigenvalues below the floor (the constraints' curvature
        # times large multipliers, far from a solution) are raised to it
        return H + _floor_in_span(H - objective * np.eye(n), np.vstack(rows), d, floor - objective)


def _floor_in_span(C, rows, d, floor):
    """What raises the eigenvalues of ``C`` (n, n), ``n = d n_basis``, to at least ``floor``
    where they are lower; shape (n, n). ``C`` is the constraints' part of the Hessian, ``sum_k
    U_k^T W_k U_k``: its columns and rows lie, per joint, in the span of the sensitivity rows
    ``rows`` (m, n_basis) of the points with a multiplier, so its eigenvectors of nonzero
    eigenvalue do too, and the eigenvalue problem is solved in that span only (``d r`` unknowns,
    ``r`` the rank of ``rows``: on an arm a few points carry a multiplier, and ``r`` is about half
    of ``n_basis``). Elsewhere ``C`` is zero: raised too if ``floor`` is positive."""
    nb = rows.shape[1]
    U, sv, _ = np.linalg.svd(rows.T, full_matrices=False)
    Q = U[:, sv > sv[0] * nb * np.finfo(float).eps]  # (n_basis, r), orthonormal
    r = Q.shape[1]
    # M[j a, l c] = sum_bb' Q[b, a] C[j b, l b'] Q[b', c]
    T = np.tensordot(C.reshape(d, nb, d, nb), Q, axes=([3], [0]))
    M = np.einsum("ba,jblc->jalc", Q, T).reshape(d * r, d * r)
    lam, V = np.linalg.eigh(M)
    low = lam < floor
    # the eigenvectors in the span, back in the coordinates of vec(zeta)
    P = np.einsum("ba,jam->jbm", Q, V[:, low].reshape(d, r, -1)).reshape(d * nb, -1)
    raised = (P * (floor - lam[low])) @ P.T
    if floor > 0:
        span = np.kron(np.eye(d), Q)  # (n, d r): the span, in the coordinates of vec(zeta)
        raised += floor * (np.eye(d * nb) - span @ span.T)
    return raised


def _flushed(a):
    """``a`` with its entries below :data:`NEGLIGIBLE` times its largest set to zero, in place."""
    magnitude = np.abs(a)
    a[magnitude < NEGLIGIBLE * magnitude.max(initial=0.0)] = 0.0
    return a


def differentiated(fun, derived=None, serialized=None):
    """``fun(u, *args) -> c`` with dense outputs: its values ``c`` (the line searches need no
    Jacobian), its first derivatives ``(c, dc/du)``, and its second, the Hessian in ``u`` of
    ``lam . c`` (``lam`` an extra input); for :class:`_Oracle`, which maps them over its points.
    Differentiated once per function (:data:`_DERIVED`, by ``serialized``, the function's
    serialized form if the caller has it: serializing a Gen3's took 3-5 ms), or ``derived`` taken
    as them (read from the cache on disk)."""

    def differentiate():
        args = [ca.SX.sym(f"a{i}", fun.sparsity_in(i)) for i in range(fun.n_in())]
        c = fun(*args)
        lam = ca.SX.sym("lam", c.numel())
        value = ca.Function(f"{fun.name()}_0", args, [ca.densify(c)])
        first = ca.Function(f"{fun.name()}_1", args, [c, ca.densify(ca.jacobian(c, args[0]))])
        second = ca.Function(
            f"{fun.name()}_2", args + [lam], [ca.densify(ca.hessian(ca.dot(lam, c), args[0])[0])]
        )
        return value, first, second

    key = fun.serialize() if serialized is None else serialized
    return _DERIVED.get(key, (lambda: tuple(derived)) if derived else differentiate)
