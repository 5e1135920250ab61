"""The CDMP problem statement: what is asked, independent of how it is solved.

    min_zeta ||zeta||^2
    s.t.     DMP dynamics with weights w - zeta, from rest at y0, towards g
             h(y(t), t) >= delta                        (safe set, tightened by delta)
             dh/dt + gamma (h - delta) >= 0             (zeroing barrier function condition)
             ||y(t) - y_nominal(t)|| <= epsilon         (optional deviation bound)
             |dy/dt| <= max_speed, |d2y/dt2| <= max_acceleration   (optional limits)
             |y(t_k) - p_k| <= r_k                      (optional via-points)

``delta`` is a small tightening (default ``2e-3`` of the motion's size) that every solver adds so
that a solution whose constraints are active still has a margin the continuous-time certificate
can prove; the certificate itself checks ``h >= 0`` (the user's ``margin`` is inside ``h``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ._interp import interpolate
from .dmp import DMP
from .errors import FieldError
from .safe_set import SafeSet


def _bound(name, value, dim):
    """A limit given as a norm bound (scalar) or per axis (list of ``dim`` values)."""
    if value is None:
        return None
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.size not in (1, dim) or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise FieldError(name, f"must be a positive number or {dim} positive numbers, got {value!r}")
    return v


@dataclass(frozen=True)
class ViaPoint:
    """Pass within ``tolerance`` of ``point`` (shape (d,)) at time ``t``."""

    t: float
    point: np.ndarray
    tolerance: float


@dataclass(frozen=True)
class Limits:
    """Kinematic limits: each ``None``, a Euclidean-norm bound (shape (1,)) or per-axis (shape (d,))."""

    max_speed: np.ndarray | None = None
    max_acceleration: np.ndarray | None = None


REQUIREMENT_TOLERANCE = 1e-3
"""Relative slack with which :meth:`Problem.violations` accepts a bound (solvers impose 0.5 %
tighter)."""
REQUIREMENT_FLOOR = 1e-6
"""Smallest deviation bound or via-point tolerance, relative to the motion's size ``scale`` (and
smallest speed or acceleration limit, relative to ``scale / tau`` or ``scale / tau^2``): the
solvers impose a bound ``b`` as ``1 - |v|^2 / b^2``, so ``b^2`` must keep precision to spare beside
the motion's own squares, and the RK4 roll-outs that check it resolve about 1e-8 of the size at the
default gains. ``1e-300`` squares to zero."""
MOTIONLESS = 1e-6
"""A nominal motion smaller than this times the smallest bounded obstacle counts as not moving
(start = goal): its own size, 1e-9 at most, would make the goal tolerance, the tightening and the
solvers' units meaningless."""


@dataclass
class Problem:
    """A CDMP problem.

    Parameters
    ----------
    dmp : DMP
        Fitted DMP, already set to the task (start ``y0``, ``goal``, ``tau``); its weights are the
        nominal ones.
    safe_set : SafeSet or JointSafeSet
    gamma : float
        ZBF rate (1/s).
    epsilon : float or None
        Deviation bound from the nominal roll-out.
    limits : Limits
    via_points : list of ViaPoint
    t_end : float or None
        End of the certified interval, default ``3 tau``.
    tighten : float or None
        ``delta`` above, in the unit of ``h``; default ``2e-3 * h_scale`` (``h_scale`` is
        ``scale`` times the safe set's Lipschitz constant, how far ``h`` can change along the
        nominal motion), or 3 times what ``h`` can fall between two
        certificate samples if that is larger (fast motions, fast obstacles), but at most half
        the start's and the goal's ``h``.
    goal_tolerance : float or None
        Default ``1e-3 * scale``.

    Attributes
    ----------
    scale : float
        The size of the nominal motion (the diagonal of its bounding box, at least ``|g - y0|``);
        for a motion that does not move (smaller than :data:`MOTIONLESS` times the smallest
        bounded obstacle), the radius of that obstacle's bounding ball: the motion has to move
        about that far to let it pass.
    h_scale : float
        ``scale`` times the safe set's ``scale_lipschitz`` (for an arm looser than the
        ``lipschitz`` its proofs use: the SQP behaved worse with the smaller tightening of the
        tighter one; :mod:`cdmp.joint_safe_set`): how far ``h``
        can change along the nominal motion (``h`` need not be in the motion's unit, e.g. metres
        for a motion in radians).
    delta, goal_tol : float
        The tightening and the goal tolerance in force: ``tighten`` and ``goal_tolerance`` as
        asked, or their defaults for this task. The fields keep what was asked (``None`` =
        default), so a problem made from this one for another task (``dataclasses.replace``,
        :meth:`with_task`) derives its own.
    """

    dmp: DMP
    safe_set: SafeSet
    gamma: float = 10.0
    epsilon: float | None = None
    limits: Limits = field(default_factory=Limits)
    via_points: list = field(default_factory=list)
    t_end: float | None = None
    tighten: float | None = None
    goal_tolerance: float | None = None
    scale: float = field(init=False)
    h_scale: float = field(init=False)
    delta: float = field(init=False)
    goal_tol: float = field(init=False)

    def __post_init__(self):
        d = self.dmp.n_dims
        if self.safe_set.dim != d:
            raise ValueError(f"the safe set is {self.safe_set.dim}-D but the motion is {d}-D")
        if not (np.isfinite(self.gamma) and self.gamma > 0):
            raise FieldError("gamma", f"must be > 0, got {self.gamma!r}")
        if self.epsilon is not None and not (np.isfinite(self.epsilon) and self.epsilon > 0):
            raise FieldError("epsilon", f"must be > 0, got {self.epsilon!r}")
        self.limits = Limits(
            _bound("limits.max_speed", self.limits.max_speed, d),
            _bound("limits.max_acceleration", self.limits.max_acceleration, d),
        )
        self.t_end = 3.0 * self.dmp.tau if self.t_end is None else float(self.t_end)
        if not self.t_end >= 3.0 * self.dmp.tau:
            raise FieldError("t_end", f"must be >= 3 tau = {3 * self.dmp.tau:.4g}, got {self.t_end!r}")
        _, y, yd, _ = self.dmp.rollout(self.t_end, 200, acceleration=False)
        size = max(np.linalg.norm(np.ptp(y, axis=0)), np.linalg.norm(self.dmp.goal - self.dmp.y0))
        obstacle = self.safe_set.obstacle_size()
        if obstacle is not None and size < MOTIONLESS * obstacle:
            size = obstacle
        self.scale = float(max(size, 1e-9))
        # h need not be in the motion's unit (metres of clearance for a motion in radians): its
        # scale is how far h can change along a motion of this size
        L = float(self.safe_set.scale_lipschitz)
        self.h_scale = L * self.scale
        self.goal_tol = 1e-3 * self.scale if self.goal_tolerance is None else float(self.goal_tolerance)
        self._check_floors()
        for i, v in enumerate(self.via_points):
            if np.shape(v.point) != (d,):
                raise FieldError(
                    f"via_points[{i}].point", f"must have {d} coordinates, got shape {np.shape(v.point)}"
                )
            if not 0 <= v.t <= self.t_end:
                raise FieldError(
                    f"via_points[{i}].t", f"must be from 0 to t_end = 3 tau = {self.t_end:.4g} s, got {v.t!r}"
                )
            if not v.tolerance >= REQUIREMENT_FLOOR * self.scale:
                raise FieldError(
                    f"via_points[{i}].tolerance",
                    f"must be >= {REQUIREMENT_FLOOR * self.scale:.3g} ({REQUIREMENT_FLOOR:g} of the "
                    f"motion's size {self.scale:.4g}), got {v.tolerance!r}",
                )
        # a safe set that can say which of its terms refuses a pose (a robot's) says it
        why = getattr(self.safe_set, "describe", None)
        h0, hg = (
            float(v)
            for v in self.safe_set.h(np.stack([self.dmp.y0, self.dmp.goal]), np.array([0.0, self.t_end]))
        )
        if h0 <= 0:
            more = f"; {why(self.dmp.y0, 0.0)}" if why else ""
            raise FieldError("start", f"{self.dmp.y0.tolist()} is not in the safe set (h = {h0:.4g}){more}")
        if hg <= 0:
            more = f"; {why(self.dmp.goal, self.t_end)}" if why else ""
            # where shapes move, the goal may be clear now and covered when the motion ends there
            when = f" at t_end = {self.t_end:.4g} s" if self.safe_set.speed > 0 else ""
            raise FieldError(
                "goal", f"{self.dmp.goal.tolist()} is not in the safe set{when} (h = {hg:.4g}){more}"
            )
        # a start or goal closer than delta to the boundary would make h >= delta unreachable
        # there: the motion starts at y0 and settles at g whatever zeta is
        if self.tighten is None:
            # at least 3x what h can fall between two certificate samples (tau / 2000 apart) at
            # twice the nominal speed plus the fastest obstacle's, so the proof can close
            speed = 2 * L * np.linalg.norm(yd, axis=1).max() + self.safe_set.speed
            self.delta = min(max(2e-3 * self.h_scale, 3 * speed * self.dmp.tau / 4000), 0.5 * h0, 0.5 * hg)
        else:
            self.delta = float(self.tighten)

    def with_task(self, goal=None, start=None, safe_set=None):
        """The same problem for a new goal or start (the DMP's weights kept) or safe set; its
        derived values (``scale``, ``delta``, ``goal_tol``) are derived again for the new task.

        Parameters
        ----------
        goal, start : array, shape (d,), optional
        safe_set : SafeSet, optional

        Returns
        -------
        Problem
        """
        return replace(
            self,
            dmp=self.dmp.with_task(y0=start, goal=goal),
            safe_set=self.safe_set if safe_set is None else safe_set,
        )

    def _check_floors(self):
        """Refuse bounds below :data:`REQUIREMENT_FLOOR` of the motion's own size, speed or acceleration."""
        floors = {
            "epsilon": (self.epsilon, self.scale, "size"),
            "limits.max_speed": (self.limits.max_speed, self.scale / self.dmp.tau, "size / tau"),
            "limits.max_acceleration": (
                self.limits.max_acceleration,
                self.scale / self.dmp.tau**2,
                "size / tau^2",
            ),
        }
        for name, (bound, unit, what) in floors.items():
            if bound is not None and np.min(bound) < REQUIREMENT_FLOOR * unit:
                raise FieldError(
                    name,
                    f"must be >= {REQUIREMENT_FLOOR * unit:.3g} ({REQUIREMENT_FLOOR:g} "
                    f"of the motion's {what}, {unit:.4g}), got {float(np.min(bound))!r}",
                )

    def violations(self, t, y, yd, ydd):
        """The requested bounds (deviation, limits, via points) that a motion breaks.

        Checked on the given samples (the certificate's grid, 1000 per ``tau``), with a relative
        slack of :data:`REQUIREMENT_TOLERANCE`; the safe set itself is the certificate's.

        Parameters
        ----------
        t : array, shape (n,)
            Uniform times from 0, as :meth:`DMP.rollout` returns them.
        y, yd, ydd : array, shape (n, d)

        Returns
        -------
        list of str
            One sentence per broken bound, empty if all hold.
        """
        out, slack = [], 1 + REQUIREMENT_TOLERANCE
        if self.epsilon is not None:
            _, y_nom, _, _ = self.dmp.rollout(t[-1], round((len(t) - 1) * self.dmp.tau / t[-1]))
            dev = np.linalg.norm(y - y_nom[: len(y)], axis=1)
            if dev.max() > self.epsilon * slack:
                k = int(np.argmax(dev))
                out.append(f"max_deviation {self.epsilon:.4g} is exceeded: {dev[k]:.4g} at t = {t[k]:.4g} s")
        for name, bound, v in (
            ("max_speed", self.limits.max_speed, yd),
            ("max_acceleration", self.limits.max_acceleration, ydd),
        ):
            if bound is None:
                continue
            ratio = (
                np.linalg.norm(v, axis=1) / bound[0] if bound.size == 1 else (np.abs(v) / bound).max(axis=1)
            )
            if ratio.max() > slack:
                k = int(np.argmax(ratio))
                out.append(f"{name} is exceeded by {100 * (ratio[k] - 1):.3g} % at t = {t[k]:.4g} s")
        for i, via in enumerate(self.via_points):
            p = interpolate(via.t, t, y)[0]
            miss = float(np.linalg.norm(p - via.point))
            if miss > via.tolerance * slack:
                out.append(f"via_points[{i}] is missed by {miss:.4g} (tolerance {via.tolerance:.4g})")
        return out
