"""The safe set of a robot arm in joint space: ``C(t) = {q : h(q, t) >= 0}``.

``h(q, t)`` is the paper's smooth minimum (:func:`~cdmp.safe_set.smin`, folded in this order) of

- the joint limits, ``q_j - lower_j - m_j`` and ``upper_j - m_j - q_j`` (radians), for the finite
  ones only (a continuous joint's limits are infinite: no term);
- the world, ``h_world(p_i(q), t) - r_i`` for every sphere ``i`` of the arm's collision cover,
  its centre ``p_i(q)`` by forward kinematics in the base frame (metres);
- self collision, ``|p_i(q) - p_j(q)| - r_i - r_j`` for the pairs ``robot.self_pairs``;
- the tool point, ``h_tool(p_tool(q), t)``;

minus ``margin``. Each term is Lipschitz in ``q`` (2-norm) with a proved constant: 1 for a joint
limit; ``L_world L_i`` for a world sphere, ``L_i >= |dp_i/dq|`` over all ``q`` being
``robot.center_speed_bound`` and ``L_world`` the world safe set's constant; for a self pair
``robot.pair_speed_bound``, at most ``L_i + L_j`` (the distance is 1-Lipschitz in ``p_i - p_j``,
and only the joints between the two links move it: :meth:`cdmp.robots.Robot._pair_speed_bound`);
``L_tool`` times the tool point's bound.
``smin`` is 1-Lipschitz in the max-norm of its arguments (its partial derivatives are >= 0 and sum
to 1), so ``h`` is Lipschitz with the largest of these constants (:attr:`JointSafeSet.lipschitz`);
in ``t`` with the fastest obstacle speed. ``smin`` is also non-decreasing in each argument, so
folding lower bounds of the terms gives a lower bound of ``h`` (:meth:`JointSafeSet.tail_lower_bound`).

The problem's scale of ``h`` and its tightening (``Problem.h_scale``, ``Problem.delta``) are
built on :attr:`JointSafeSet.sphere_lipschitz`, the same largest constant with a self pair at
``L_i + L_j``: the SQP behaved worse with the smaller tightening of the tighter constant (more
iterations, less clearance), while the proofs (the certificate, the screening, the dense
checks) take the tighter :attr:`JointSafeSet.lipschitz`.

The robot is any object with the attributes of :func:`cdmp.robots.load_robot`'s models: ``name``,
``lower``, ``upper``, ``radii`` (m,), ``self_pairs`` (p, 2), ``centers(ns, q)``,
``tool_point(ns, q)``, ``cover_and_tool(q)``, ``center_speed_bound`` (m,), ``pair_speed_bound``
(p,) and ``tool_speed_bound``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import FieldError
from .safe_set import fold
from .self_pairs import SelfPairs, pair_distance
from .shapes import CASADI, NUMPY


def _rows(ns, A, n_rows):
    """The rows of a term-major block: numpy ``(n, k)`` -> ``k`` arrays (n,); CasADi ``(k, 1)``
    -> ``k`` entries. Numpy data carry samples first (the robot's convention), the formulas here
    want the term index first; contiguous, as every term is then read once per fold."""
    return list(np.ascontiguousarray(A.T)) if ns is NUMPY else [A[i] for i in range(n_rows)]


def _xyz(C):
    """Coordinates of sphere centres, CasADi ``(m, 3)`` -> 3 columns (m, 1): a world formula
    evaluates every sphere at once (numpy's come so from :meth:`JointSafeSet._points`)."""
    return [C[:, k] for k in range(3)]


H_CHUNK = 1024
"""Poses per evaluation in :meth:`JointSafeSet.h`: a chunk's arrays stay in the cache, and the
self pairs are screened per chunk; the values are the same whatever the chunks."""


def _column(ns, v):
    """Per-term constants (k,) against a block of terms: numpy (k, n) needs (k, 1)."""
    return v[:, None] if ns is NUMPY else v


class JointSafeSet:
    """Safe set in joint space of a robot arm (see the module docstring).

    Parameters
    ----------
    robot : robot model
        As returned by :func:`cdmp.robots.load_robot`.
    world : SafeSet or None
        Obstacles and workspace in the base frame (3-D), applied to every sphere of the arm.
    joint_margin : float or array, shape (n_joints,)
        Clearance from each joint limit (radians), ``>= 0``.
    self_collision : bool
        Keep the sphere pairs ``robot.self_pairs`` apart.
    tool : SafeSet or None
        Constraints on the tool point (3-D, base frame).
    blend : float
        Smooth-minimum radius ``k`` of the composition, ``>= 0``.
    margin : float
        Clearance subtracted from the composition, ``>= 0``.
    """

    def __init__(
        self, robot, world=None, joint_margin=0.0, self_collision=True, tool=None, blend=0.0, margin=0.0
    ):
        self.robot = robot
        self.lower = np.asarray(robot.lower, dtype=float)
        self.upper = np.asarray(robot.upper, dtype=float)
        self.dim = self.lower.size
        for name, s in (("world", world), ("tool", tool)):
            if s is not None and s.dim != 3:
                raise FieldError(name, f"must be a 3-D safe set (base frame), got {s.dim}-D")
        self.world, self.tool = world, tool
        m = (
            np.broadcast_to(np.asarray(joint_margin, dtype=float), self.lower.shape)
            if np.size(joint_margin) in (1, self.dim)
            else None
        )
        if m is None or not np.all(np.isfinite(m) & (m >= 0)):
            raise FieldError("joint_margin", f"must be >= 0, one number or {self.dim}, got {joint_margin!r}")
        narrow = np.flatnonzero(self.lower + m >= self.upper - m)
        if narrow.size:
            raise FieldError("joint_margin", f"leaves no room in the limits of joint {int(narrow[0]) + 1}")
        self.joint_margin = m.copy()
        # (joint, side, bound) of each finite limit, in folding order; side +1 for a lower bound
        lo, hi = self.lower + m, self.upper - m
        self._limits = [
            (j, side, b)
            for j in range(self.dim)
            for side, b in ((1.0, lo[j]), (-1.0, hi[j]))
            if np.isfinite(b)
        ]
        self.self_collision = bool(self_collision)
        self.blend, self.margin = float(blend), float(margin)
        if not (np.isfinite(self.blend) and self.blend >= 0):
            raise FieldError("blend", f"must be >= 0, got {blend!r}")
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise FieldError("margin", f"must be >= 0, got {margin!r}")
        self._radii = np.asarray(robot.radii, dtype=float)
        self._L = np.asarray(robot.center_speed_bound, dtype=float)
        pairs = (
            np.asarray(robot.self_pairs, dtype=int).reshape(-1, 2)
            if self.self_collision
            else np.zeros((0, 2), dtype=int)
        )
        self._pairs = pairs
        self._pair_L = np.asarray(robot.pair_speed_bound, dtype=float) if len(pairs) else np.zeros(0)
        anywhere = robot.cover_and_tool(np.zeros((1, self.dim)))[0][..., 0]
        self._self = (
            SelfPairs(pairs, self._radii, self._pair_L, robot.sphere_link, anywhere) if len(pairs) else None
        )
        if not (self._limits or len(pairs) or world is not None or tool is not None):
            raise ValueError(
                "the joint safe set constrains nothing: no finite joint limit, world, tool or self pair"
            )
        self._casadi = {}

    # ------------------------------------------------------------------ structure
    @property
    def lipschitz(self):
        """Proved Lipschitz constant of ``h`` in ``q`` (2-norm; metres per radian where a
        distance term binds): the largest over the terms (module docstring)."""
        return self._largest(self._pair_L)

    @property
    def sphere_lipschitz(self):
        """A looser Lipschitz constant of ``h`` in ``q``, each self pair bounded by its two
        spheres' speeds ``L_i + L_j``: the one the problem's scale of ``h`` and its tightening
        are built on (:attr:`scale_lipschitz`, module docstring)."""
        return self._largest(self._L[self._pairs[:, 0]] + self._L[self._pairs[:, 1]])

    @property
    def scale_lipschitz(self):
        """The Lipschitz constant a :class:`~cdmp.problem.Problem`'s scales of ``h`` are built on
        (``h_scale``, the default ``delta``): :attr:`sphere_lipschitz` (module docstring)."""
        return self.sphere_lipschitz

    def _largest(self, pair_constants):
        """The largest of the terms' constants, the self pairs' given (p,)."""
        constants = [1.0, float(np.max(pair_constants, initial=0.0))]
        if self.world is not None and self._L.size:
            constants.append(self.world.lipschitz * float(self._L.max()))
        if self.tool is not None:
            constants.append(self.tool.lipschitz * float(self.robot.tool_speed_bound))
        return max(constants)

    @property
    def speed(self):
        """Lipschitz constant of ``h`` in ``t``: the fastest obstacle (world or tool) speed."""
        return max([0.0] + [s.speed for s in (self.world, self.tool) if s is not None])

    @property
    def is_time_varying(self):
        """True if any obstacle moves."""
        return self.speed > 0

    def structure(self):
        """A key that is equal for joint safe sets that differ only in shape parameters."""
        return (
            self.robot.name,
            self._radii.size,
            len(self._pairs),
            None if self.world is None else self.world.structure(),
            None if self.tool is None else self.tool.structure(),
            tuple(self.joint_margin),
            self.blend,
            self.margin,
        )

    def params(self):
        """The world's shape parameters, then the tool's; shape (n_params,)."""
        return np.concatenate([np.zeros(0)] + [s.params() for s in (self.world, self.tool) if s is not None])

    def obstacle_size(self):
        """The smallest bounded world obstacle's radius divided by :attr:`sphere_lipschitz`: how
        far (radians) the arm must move at least to let it pass (a motion's scale, built on that
        constant as the problem's other scales are); ``None`` if there is none."""
        size = None if self.world is None else self.world.obstacle_size()
        return None if size is None else size / self.sphere_lipschitz

    # ------------------------------------------------------------------ the barrier function
    def _terms(self, ns, q, t, p, kept=None, bounded=True):
        """The terms of the smooth minimum in folding order (every one, or the joint limits, the
        tool and the world spheres and self pairs ``kept = (spheres, pairs)``, index arrays into
        the cover and ``robot.self_pairs``): numpy an array (n_terms, n) for ``q`` of shape (n,
        n_joints), CasADi a list of scalars for ``q`` of shape (n_joints, 1). With ``bounded``,
        numpy's self pairs are only those that can change :func:`fold`, and only where they can
        (:meth:`cdmp.self_pairs.SelfPairs.terms`): the fold is the same, but not the rows."""
        spheres = np.arange(self._radii.size) if kept is None else np.asarray(kept[0], dtype=int)
        pairs = self._pairs if kept is None else self._pairs[np.asarray(kept[1], dtype=int)]
        spheres = spheres if self.world is not None else spheres[:0]
        joints = _rows(ns, q, self.dim)
        blocks = [[side * (joints[j] - b) for j, side, b in self._limits]]
        n_world = 0 if self.world is None else len(self.world.params())
        xyz, tool = self._points(ns, q, spheres.size or len(pairs), self.tool is not None)
        if spheres.size or len(pairs):
            if spheres.size:
                world = xyz if kept is None else [c[spheres] for c in xyz]
                values = self.world._formula(ns, world, t, p[:n_world])
                blocks.append(values - _column(ns, self._radii[spheres]))
            if len(pairs) and ns is NUMPY and bounded:
                before = np.min(
                    [np.full(len(q), np.inf)] + [np.min(b, axis=0) for b in blocks if len(b)], axis=0
                )
                blocks.append(self._self.terms(q, xyz, before, self.blend))
            elif len(pairs):
                i, j = pairs[:, 0], pairs[:, 1]
                reach = _column(ns, self._radii[i] + self._radii[j])
                blocks.append(pair_distance(ns, [c[i] for c in xyz], [c[j] for c in xyz], reach))
        if self.tool is not None:
            blocks.append([self.tool._formula(ns, tool, t, p[n_world:])])
        if ns is NUMPY:
            return np.vstack(
                [
                    np.reshape(np.broadcast_arrays(*b, np.empty(len(q)))[:-1], (-1, len(q)))
                    if isinstance(b, list)
                    else b
                    for b in blocks
                ]
            )
        return [v for b in blocks for v in (b if isinstance(b, list) else [b[k] for k in range(b.numel())])]

    def _points(self, ns, q, cover, tool):
        """The sphere centres as 3 coordinates, numpy (m, n) each, CasADi columns (m, 1), and the
        tool point as 3 coordinates, (n,) or scalars: numpy both from one forward kinematics,
        CasADi each only if asked (else None)."""
        if ns is NUMPY:
            C, p = self.robot.cover_and_tool(q)
            return list(C), list(p)
        return (
            _xyz(self.robot.centers(ns, q)) if cover else None,
            _rows(ns, self.robot.tool_point(ns, q), 3) if tool else None,
        )

    def _formula(self, ns, q, t, p, kept=None):
        return fold(ns, self._terms(ns, q, t, p, kept), self.blend) - self.margin

    def terms_near(self, X, t, reach):
        """The world spheres and self pairs whose terms come within ``reach`` of 0 along the
        motion ``X`` (n, n_joints) at times ``t`` (n,), as ``kept`` of :meth:`casadi_function`;
        the closest one at least, so that a function of them has a term."""
        q = np.atleast_2d(X)
        xyz, _ = self._points(NUMPY, q, True, False)
        m = self._radii.size if self.world is not None else 0
        low = np.zeros(0)
        if m:
            n_world = len(self.world.params())
            low = (self.world._formula(NUMPY, xyz, t, self.params()[:n_world]) - self._radii[:, None]).min(
                axis=1
            )
        spheres = np.flatnonzero(low < reach)
        pairs = np.zeros(0, dtype=int) if self._self is None else self._self.near(xyz, reach)
        if spheres.size or pairs.size or not (m or len(self._pairs)):
            return spheres, pairs
        # none near: the closest term, a sphere's where a pair's is not smaller
        pair = None if self._self is None else self._self.closest(xyz, low.min() if m else np.inf)
        return (spheres, np.array([pair])) if pair is not None else (np.array([int(np.argmin(low))]), pairs)

    def h(self, X, t=0.0):
        """Barrier function ``h(q, t)`` on batched joint vectors.

        Parameters
        ----------
        X : array, shape (n, n_joints)
        t : float or array, shape (n,)

        Returns
        -------
        array, shape (n,)
        """
        X, t, p = np.atleast_2d(np.asarray(X, dtype=float)), np.asarray(t, dtype=float), self.params()
        parts = [
            self._formula(NUMPY, X[a : a + H_CHUNK], t if t.ndim == 0 else t[a : a + H_CHUNK], p)
            for a in range(0, max(len(X), 1), H_CHUNK)
        ]
        return np.concatenate(parts) + 0 * X[:, 0]

    def casadi_function(self, kept=None):
        """CasADi function ``(q (n_joints,), t, p (n_params,)) -> (h, dh/dq (n_joints,), dh/dt)``
        of every term, or of the world spheres and self pairs ``kept = (spheres, pairs)`` only
        (see :meth:`_terms`), built once for each. Leaving terms out of a smooth minimum only
        raises it (``smin`` is non-decreasing in each argument and below each), so such an ``h``
        is an optimistic model for a solver's iterations: the dense checks and the certificate
        take :meth:`h`, which has every term."""
        key = None if kept is None else (tuple(np.asarray(kept[0], int)), tuple(np.asarray(kept[1], int)))
        if key not in self._casadi:
            q, t = ca.SX.sym("x", self.dim), ca.SX.sym("t")
            p = ca.SX.sym("p", len(self.params()))
            h = self._formula(CASADI, q, t, p, kept)
            self._casadi[key] = ca.Function(
                "h",
                [q, t, p],
                [h, ca.gradient(h, q), ca.gradient(h, t)],
                ["x", "t", "p"],
                ["h", "dh_dx", "dh_dt"],
            )
        return self._casadi[key]

    def tail_lower_bound(self, center, t0, radius):
        """Lower bound of ``h(q, t)`` over the ball ``|q - center| <= radius`` for all ``t >= t0``.

        Each term is bounded below on the ball by its value at ``center`` minus its Lipschitz
        constant times ``radius`` (the world and tool terms by their safe sets' own tail bounds
        on the ball of radius ``L_i radius`` around the point, which also covers moving
        obstacles); ``smin`` is non-decreasing in each argument, so the fold of these bounds
        bounds ``h``.
        """
        q = np.asarray(center, dtype=float).reshape(1, -1)
        C, tool = (c[..., 0] for c in self.robot.cover_and_tool(q))  # (3, m), (3,)
        C = C.T
        blocks = [np.array([side * (q[0, j] - b) - radius for j, side, b in self._limits])]
        if self.world is not None:
            blocks.append(self.world.tail_lower_bound(C, t0, self._L * radius) - self._radii)
        if len(self._pairs):
            i, j = self._pairs[:, 0], self._pairs[:, 1]
            term = pair_distance(NUMPY, list(C[i].T), list(C[j].T), self._radii[i] + self._radii[j])
            blocks.append(term - self._pair_L * radius)
        if self.tool is not None:
            reach = self.tool.lipschitz * float(self.robot.tool_speed_bound) * radius
            blocks.append(np.array([self.tool.tail_lower_bound(tool, t0, reach)]))
        bounds = np.concatenate(blocks)
        return float(fold(NUMPY, bounds[:, None], self.blend)[0]) - self.margin

    # ------------------------------------------------------------------ explaining a refusal
    def describe(self, x, t=0.0):
        """The smallest term of ``h`` at the pose ``x`` (n_joints,) in words, for an error message
        (one line): which joint limit, which world shape against a sphere of which link, which
        self pair of links, or which shape of the tool point's set, and the term's value; for a
        term of the cover, how far the cover may reach beyond the meshes (the robot's
        ``cover_excess``, m by link name, where it has one); and the margin ``h`` takes off
        them."""
        less = f", less the margin {self.margin:.4g}" if self.margin else ""
        return self._worst_term(x, t) + less

    def _worst_term(self, x, t):
        q = np.asarray(x, dtype=float).reshape(1, self.dim)
        T = self._terms(NUMPY, q, t, self.params(), bounded=False)[:, 0]
        k = int(np.argmin(T))
        value, n_lim = float(T[k]), len(self._limits)
        m = self._radii.size if self.world is not None else 0
        if k < n_lim:
            j, side, bound = self._limits[k]
            return (
                f"worst term: the {'lower' if side > 0 else 'upper'} limit of joint "
                f"{self.robot.joint_names[j]} ({value:.4g} rad: q = {q[0, j]:.4g} against "
                f"{bound:.4g}, the limit less the joint margin)"
            )
        if k < n_lim + m:
            i = k - n_lim
            shape = self.world.worst_shape(self.robot.centers(NUMPY, q)[0, i], t)
            return (
                f"worst term: the world's {shape} against a sphere of {self._link(i)} ({1e3 * value:.1f} mm"
                f"{self._excess([i])})"
            )
        if k < n_lim + m + len(self._pairs):
            i, j = self._pairs[k - n_lim - m]
            return (
                f"worst term: self collision of {self._link(i)} / {self._link(j)} ({1e3 * value:.1f} mm"
                f"{self._excess([i, j])})"
            )
        shape = self.tool.worst_shape(self.robot.tool_point(NUMPY, q)[0], t)
        return f"worst term: the tool point's {shape} ({1e3 * value:.1f} mm)"

    def _link(self, sphere):
        names = getattr(self.robot, "link_names", None)
        link = int(self.robot.sphere_link[sphere])
        return f"link {link}" if names is None else names[link]

    def _excess(self, spheres):
        excess = getattr(self.robot, "cover_excess", None) or {}
        known = [excess.get(self._link(i)) for i in spheres]
        if not known or None in known:
            return "; the collision cover may be larger than the meshes"
        return f"; the collision cover may be up to {1e3 * max(known):.0f} mm larger than the meshes"
