"""Inverse kinematics of the tool point, inside the joint limits, continuous along a path.

For a target ``y`` (base frame, m), the pose is the one nearest a reference posture ``q_ref``
that puts the tool point there::

    min_q  1/2 |q - q_ref|^2     s.t.  p(q) = y,   lo <= q <= hi             (exact)

with ``p`` the robot's tool-point FK (written once over the namespace; CasADi gives its exact
derivatives), solved by CasADi's SQP (``sqpmethod``) with DAQP for its QPs. ``q_ref`` resolves a
redundant arm's self-motion: along a path it is the seed (the scenario's start, else a rest
posture), and sample ``k``'s search starts at sample ``k - 1``'s pose, so the joint path begins
at the start when the start puts the tool on the first point, is as continuous as the targets,
and closes where the path closes. (With the rest posture as ``q_ref`` whatever the start, Gen3
paths from a start 3-4 rad away from it began there instead and jumped by up to 3.6 rad between
samples where the pose nearest it changed branch.) The joint limits (less a margin) are bounds.
Where the exact problem fails (a point out of reach, or no step that stays in the bounds), the
pose is the closest one the limits allow::

    min_q  1/2 |p(q) - y|^2 + 1/2 w^2 |q - q_ref|^2     s.t.  lo <= q <= hi   (closest)

solved by IPOPT (an SQP on it stalls: its Hessian is indefinite off the target), then the exact
problem again, by IPOPT from there (the SQP tends to stop where it stopped before). Every pose is
clipped into the bounds and its error ``|p(q) - y|`` measured afterwards, so what is reported is
what the pose does, whatever a solver said. Orientation is left free. Measurements (speed,
error, the SciPy alternative) are in benchmarks/README.md (``benchmarks/bench_ik.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from cdmp.shapes import CASADI

REST = {
    "kinova_gen3": np.array([0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57]),
    "panda": np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]),
}
"""The makers' home poses of the built-in models (Kinova's "home", Franka's "ready")."""
REST_WEIGHT = 1e-2
"""``w`` of the closest problem: weak, so the point dominates (1 rad from ``q_ref`` weighs as 1 cm)."""
EXACT = 1e-9
"""Largest error (m) of an exact solve taken as met; above it the closest problem is solved."""
AT_LIMIT = 1e-6
"""A joint within this (rad) of its bound counts as at the limit."""

_QUIET = {"print_time": False, "error_on_fail": False}


@dataclass(frozen=True)
class IKSolution:
    """Poses found for a tool-point path.

    Attributes
    ----------
    q : array, shape (n, n_joints)
    error : array, shape (n,)
        ``|p(q_k) - y_k|`` (m).
    at_limit : array of bool, shape (n,)
        Samples with a joint at its (inset) bound, where the limits may have cost accuracy.
    """

    q: np.ndarray
    error: np.ndarray
    at_limit: np.ndarray

    @property
    def max_error(self):
        return float(self.error.max())

    @property
    def rms_error(self):
        return float(np.sqrt(np.mean(self.error**2)))

    def report(self):
        """The JSON form: ``max_error``, ``rms_error`` (m), ``at_limit`` (any sample)."""
        return {
            "max_error": self.max_error,
            "rms_error": self.rms_error,
            "at_limit": bool(self.at_limit.any()),
        }


def rest_posture(robot):
    """The robot's rest posture, shape (n_joints,): its maker's home pose (:data:`REST`), else the
    middle of each joint's limits (0 for a joint without limits)."""
    n = len(robot.joint_names)
    if robot.name in REST and len(REST[robot.name]) == n:
        return REST[robot.name].copy()
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    return np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)


class ToolIK:
    """The IK of a robot's tool point, built once (two CasADi NLPs), solved for any path.

    Parameters
    ----------
    robot : robot model
        With ``name``, ``joint_names``, ``lower``, ``upper`` and ``tool_point(ns, q)``.
    joint_margin : float or array, shape (n_joints,)
        Poses keep this far (rad) inside every joint limit.
    rest : array, shape (n_joints,), optional
        The rest posture, the reference of a path without a seed (default :func:`rest_posture`).
    """

    def __init__(self, robot, joint_margin=0.0, rest=None):
        n = len(robot.joint_names)
        self.lower = np.asarray(robot.lower, float) + joint_margin
        self.upper = np.asarray(robot.upper, float) - joint_margin
        self.rest = rest_posture(robot) if rest is None else np.asarray(rest, float).reshape(n)
        q, y, ref = ca.SX.sym("q", n), ca.SX.sym("y", 3), ca.SX.sym("ref", n)
        p = robot.tool_point(CASADI, q)
        self._tool = ca.Function("tool", [q], [p])
        nlp = {"x": q, "p": ca.vertcat(y, ref)}
        exact = {"f": 0.5 * ca.sumsqr(q - ref), "g": p - y}
        self._exact = ca.nlpsol(
            "ik_exact",
            "sqpmethod",
            {**nlp, **exact},
            {
                **_QUIET,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "qpsol": "daqp",
                "qpsol_options": {"error_on_fail": False},
                "tol_pr": 1e-12,
                "tol_du": 1e-10,
            },
        )
        ipopt = {**_QUIET, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12}}
        self._closest = ca.nlpsol(
            "ik_closest",
            "ipopt",
            {**nlp, "f": 0.5 * ca.sumsqr(p - y) + 0.5 * REST_WEIGHT**2 * ca.sumsqr(q - ref)},
            ipopt,
        )
        self._polish = ca.nlpsol("ik_polish", "ipopt", {**nlp, **exact}, ipopt)

    def _error(self, q, target):
        return float(np.linalg.norm(np.asarray(self._tool(q)).ravel() - target))

    def _solve(self, solver, q0, target, ref, **bounds):
        out = solver(x0=q0, p=np.r_[target, ref], lbx=self.lower, ubx=self.upper, **bounds)
        q = np.clip(np.asarray(out["x"]).ravel(), self.lower, self.upper)
        return q, self._error(q, target)

    def pose(self, target, seed, ref=None):
        """The pose for one target (3,) nearest ``ref`` (n_joints,; default the rest posture), the
        search started at ``seed`` (n_joints,); and its error."""
        ref = self.rest if ref is None else ref
        q0 = np.clip(seed, self.lower, self.upper)
        q, error = self._solve(self._exact, q0, target, ref, lbg=0.0, ubg=0.0)
        if error <= EXACT and self._exact.stats()["success"]:
            return q, error
        closest, far = self._solve(self._closest, q0, target, ref)
        q, error = self._solve(self._polish, closest, target, ref, lbg=0.0, ubg=0.0)
        return (q, error) if error < far else (closest, far)

    def solve(self, targets, seed=None, tolerance=None):
        """Poses along a path, each nearest ``seed``, each search started at the previous pose.

        Parameters
        ----------
        targets : array, shape (n, 3)
            Tool-point path in the base frame (m), in order.
        seed : array, shape (n_joints,), optional
            The reference posture and the start of the first search (default: the rest posture).
        tolerance : float, optional
            Stop at the first sample whose error exceeds it (the solution then ends there): a
            point out of reach costs two IPOPT solves, and a path given in the wrong unit is out
            of reach at every sample.

        Returns
        -------
        IKSolution
            Of the first ``n`` samples, or fewer if ``tolerance`` stopped it.
        """
        targets = np.asarray(targets, float).reshape(-1, 3)
        ref = q = self.rest if seed is None else np.asarray(seed, float).reshape(self.rest.shape)
        poses, errors = [], []
        for target in targets:
            q, error = self.pose(target, q, ref)
            poses.append(q)
            errors.append(error)
            if tolerance is not None and error > tolerance:
                break
        poses = np.array(poses).reshape(len(errors), len(self.rest))
        at_limit = np.any((poses <= self.lower + AT_LIMIT) | (poses >= self.upper - AT_LIMIT), axis=1)
        return IKSolution(poses, np.array(errors), at_limit)
