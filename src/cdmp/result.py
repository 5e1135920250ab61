"""The result of a CDMP solve and its JSON form."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

import numpy as np

from .certify import Certificate
from .dmp import DMP

STATUSES = ("certified", "unsafe", "infeasible", "solver_failed")
"""``certified``: the executed motion is proved safe and reaches the goal; ``unsafe``: the solver
returned a solution but the certificate fails; ``infeasible``: the solver proved or reported local
infeasibility; ``solver_failed``: any other solver trouble (iteration limit, numerical error)."""


@dataclass
class Result:
    """Outcome of a solve.

    Attributes
    ----------
    status : str
        One of :data:`STATUSES`.
    message : str
    dmp : DMP
        The DMP to execute, with weights ``w - zeta``.
    weights_nominal : array, shape (n_basis, d)
    zeta : array, shape (n_basis, d)
    trajectory : dict
        ``t`` (n,), ``y`` (n, d), ``yd`` (n, d) of the executed motion up to ``t_end``.
    certificate : Certificate
    timing : dict
        ``build_s``, ``solve_s``, ``certify_s``, ``total_s``.
    solver : dict
        ``method``, ``n_points``, ``iterations``; how the solver's run ended, SciPy's way:
        ``status`` (a value of :class:`~cdmp.solvers.Outcome`), ``success`` and ``message``; and
        method-specific entries.
    robot : dict or None
        For an arm planned in joint space: ``model``, ``joint_names`` (the order of ``y``'s
        columns) and ``lipschitz``, the proved constant of ``h`` in ``q`` (m/rad). The tool
        point's path is then ``trajectory['tool']`` (n, 3).
    mujoco_check : dict or None
        For an arm: the independent check on its real meshes in MuJoCo
        (:func:`cdmp.robots.mujoco_check.check_plan`), or ``ran: False`` and the ``reason``.
    ik : dict or None
        For an arm whose demonstration or goal was Cartesian: the inverse kinematics' tool-point
        ``max_error`` and ``rms_error`` (m), ``at_limit`` (a pose at a joint limit less the
        margin), ``samples`` (of the demonstration), ``tolerance`` and ``goal_error``
        (:attr:`cdmp.scenario.Scenario.ik`).
    """

    status: str
    message: str
    dmp: DMP
    weights_nominal: np.ndarray
    zeta: np.ndarray
    trajectory: dict
    certificate: Certificate
    timing: dict
    solver: dict = field(default_factory=dict)
    robot: dict | None = None
    mujoco_check: dict | None = None
    ik: dict | None = None

    @property
    def certified(self):
        """True only when the certificate proved the continuous-time motion safe and the motion
        meets every requested bound."""
        return self.status == "certified" and self.certificate.certified

    def control_samples(self, rate=1000.0):
        """The executed motion at exactly ``rate`` Hz from ``t = 0`` to the first sample at or
        after ``trajectory['t'][-1]`` (after ``t_end`` the certificate's tail ball holds it), from
        the DMP to execute.

        Returns
        -------
        t : array, shape (n,)
        y, yd, ydd : array, shape (n, d)
        """
        dt = 1.0 / rate
        n_steps = max(1, int(np.ceil(self.trajectory["t"][-1] / dt - 1e-9)))
        # samples_per_tau = tau * rate makes the DMP's own step exactly dt over n_steps * dt
        _, y, yd, ydd = self.dmp.rollout(n_steps * dt, self.dmp.tau * rate)
        return np.arange(n_steps + 1) * dt, y, yd, ydd

    def to_dict(self):
        dmp = self.dmp.to_dict()
        dmp["weights_nominal"] = np.asarray(self.weights_nominal).tolist()
        return {
            "status": self.status,
            "certified": self.certified,
            "message": self.message,
            "dmp": dmp,
            "zeta": np.asarray(self.zeta).tolist(),
            "trajectory": {k: np.asarray(v).tolist() for k, v in self.trajectory.items()},
            "certificate": self.certificate.to_dict(),
            "timing": dict(self.timing),
            "solver": dict(self.solver),
            **({} if self.robot is None else {"robot": dict(self.robot)}),
            **({} if self.mujoco_check is None else {"mujoco_check": dict(self.mujoco_check)}),
            **({} if self.ik is None else {"ik": dict(self.ik)}),
        }

    def to_json(self, indent=None):
        """JSON text of :meth:`to_dict`; with ``indent``, the objects are indented and every list
        stays on one line."""
        data = self.to_dict()
        if indent is None:
            return json.dumps(data, allow_nan=False)
        # the indenting encoder is pure Python and put each of the trajectory's numbers on a line
        # of its own; the lists are encoded by the C encoder instead and put in place of markers
        lists = []

        def mark(value):
            if isinstance(value, dict):
                return {k: mark(v) for k, v in value.items()}
            if isinstance(value, list):
                lists.append(json.dumps(value, allow_nan=False))
                return f"\0{len(lists) - 1}"
            return value

        text = json.dumps(mark(data), indent=indent, allow_nan=False)
        if text.count(_MARK) != len(lists):  # a string of the result's own holds the marker
            return json.dumps(data, indent=indent, allow_nan=False)
        return re.sub(rf'"{re.escape(_MARK)}(\d+)"', lambda m: lists[int(m.group(1))], text)


_MARK = json.dumps("\0")[1:-1]
"""How JSON writes the NUL character that starts the markers of :meth:`Result.to_json`."""
