"""Scenario files: the YAML schema (pydantic) and its translation into a :class:`~cdmp.Problem`.

This is the only module of cdmp that reads files. A scenario names a demonstration (a CSV file
with header ``t,x,y[,z...]``, or inline samples), the DMP meta-parameters, the task (start, goal,
tau), the safe set, the CDMP options and the solver; paths are relative to the YAML file::

    demonstration: {file: demo.csv}
    dmp: {n_basis: 20, alpha_z: 25.0}
    goal: [0.6, 0.0, 0.0]
    safe_set:
      avoid: [{type: sphere, center: [0.3, 0.0, 0.0], radius: 0.05}]
      margin: 0.01
    zbf: {gamma: 10.0}
    solver: {method: exact}

With a ``robot:`` block (``model: kinova_gen3 | panda`` or a path, or ``urdf: PATH`` / ``mjcf:
PATH``, exactly one; ``tool``, ``joint_margin``, ``self_collision``, ``tool_safe_set``) the
demonstration, ``start`` and ``goal`` are joint vectors in the model's joint order, the shapes
are in the robot's base frame, and the safe set is a :class:`~cdmp.joint_safe_set.JointSafeSet`
(joint limits, the arm's spheres clear of the shapes, self collision, the tool point's set); the
models come from the optional extra ``cdmp[robots]``.
A robot's demonstration may instead be the tool point's path (``demonstration: {file: F, space:
cartesian}``, ``t,x,y,z``) and its goal a tool point (``goal: {position: [x, y, z]}``), turned
into joint vectors by the IK of :mod:`cdmp.robots.ik` (:func:`_joint_task`).

Every invalid input raises :class:`ScenarioError` with a one-line message ``FILE: field message``
(``scenario.yaml: safe_set.avoid[0].radius must be > 0, got -1.0``). Rules that a core constructor
already enforces (sizes of shapes, DMP gains, limits, start and goal in the safe set) are checked
there, once; this module only says *where* in the file the offending value is.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import FieldError, ScenarioError
from ..problem import Problem
from ..shapes import NUMPY
from ..solvers import solve
from ._errors import _short as _short
from ._errors import _validate
from ._files import MAX_FILE_BYTES, MAX_YAML_DEPTH, MAX_YAML_VALUES, _demonstration, read_yaml
from ._problem import _coordinates, _problem
from ._spec import (
    GOAL_FORMS,
    IK_TOLERANCE,
    MAX_ABS,
    MAX_DIMS,
    MAX_FACES,
    MAX_SAMPLES,
    MAX_SHAPES,
    MAX_VIA_POINTS,
    MIN_SAMPLES,
    N_POINTS_RANGE,
    ROBOT_SOURCES,
    SHAPES,
    Bound,
    DemonstrationSpec,
    DMPSpec,
    LimitsSpec,
    Number,
    PointsSpec,
    PositionSpec,
    RobotSpec,
    SafeSetSpec,
    ScenarioSpec,
    Shapes,
    ShapeSpec,
    SolverSpec,
    Vector,
    ViaPointSpec,
    ZBFSpec,
)

__all__ = [
    "Scenario",
    "load_scenario",
    "read_yaml",
    "ScenarioError",
    "MAX_FILE_BYTES",
    "MAX_YAML_VALUES",
    "MAX_YAML_DEPTH",
    "MIN_SAMPLES",
    "MAX_ABS",
    "MAX_SAMPLES",
    "MAX_DIMS",
    "MAX_SHAPES",
    "MAX_FACES",
    "MAX_VIA_POINTS",
    "IK_TOLERANCE",
    "N_POINTS_RANGE",
    "Number",
    "Vector",
    "SHAPES",
    "ShapeSpec",
    "PointsSpec",
    "DemonstrationSpec",
    "GOAL_FORMS",
    "PositionSpec",
    "DMPSpec",
    "Shapes",
    "SafeSetSpec",
    "ZBFSpec",
    "Bound",
    "LimitsSpec",
    "ViaPointSpec",
    "SolverSpec",
    "ROBOT_SOURCES",
    "RobotSpec",
    "ScenarioSpec",
]




# ---------------------------------------------------------------------------------- the result
@dataclass(frozen=True)
class Scenario:
    """A loaded scenario.

    Attributes
    ----------
    path : Path
    problem : Problem
    demonstration : tuple (T (n,), Y (n, d))
        The demonstrated samples the DMP was fitted to.
    method : str
        Solver method, one of :data:`cdmp.solvers.METHODS`.
    n_points : int or None
        Solver grid size; ``None`` leaves the method's default.
    time_limit : float or None
        Seconds a solve may take; ``None`` leaves the method's default.
    inputs : tuple of Path
        The files the scenario was read from (the YAML file, and the CSV file if any).
    robot : robot model or None
        The arm of a ``robot:`` scenario (:func:`cdmp.robots.load_robot`), whose joint vectors
        the motion is; its safe set is then a :class:`~cdmp.joint_safe_set.JointSafeSet`.
    ik : dict or None
        With a Cartesian demonstration or goal, the IK's report (``max_error``, ``rms_error`` in
        m, ``at_limit``, ``samples``, ``tolerance``, ``goal_error`` for a Cartesian goal); the
        result's ``ik``.
    """

    path: Path
    problem: Problem
    demonstration: tuple
    method: str = "exact"
    n_points: int | None = None
    time_limit: float | None = None
    inputs: tuple = ()
    robot: object = None
    ik: dict | None = None

    def solve(self, method=None, n_points=None, time_limit=None):
        """Solve the problem with the scenario's solver, or the ``method`` / ``n_points`` /
        ``time_limit`` given.

        Raises
        ------
        ScenarioError
            If the method refuses the problem or its options (a solver raises a
            :class:`~cdmp.errors.FieldError` for a feature it does not support, such as via points
            with collocation, or an option out of range). Any other error inside a solver is a bug
            and is not turned into an input error.
        """
        method = method or self.method
        n_points = self.n_points if n_points is None else n_points
        options = {} if n_points is None else {"n_points": n_points}
        time_limit = self.time_limit if time_limit is None else time_limit
        try:
            result = solve(self.problem, method, time_limit=time_limit, **options)
        except FieldError as err:
            raise ScenarioError(
                self.path, f"solver.method {method} cannot solve this scenario: {err}"
            ) from err
        if self.robot is not None:
            result.robot = {
                "model": self.robot.name,
                "joint_names": list(self.robot.joint_names),
                "lipschitz": self.problem.safe_set.lipschitz,
            }
            result.trajectory["tool"] = self.robot.tool_point(NUMPY, result.trajectory["y"])
            result.ik = None if self.ik is None else dict(self.ik)
            _check_in_mujoco(result, self.robot, self.problem.safe_set.world)
        return result


def _check_in_mujoco(result, robot, world):
    """Add the independent MuJoCo check to a robot's ``result``, and withdraw a certificate that it
    contradicts.

    The certificate proves the sphere cover clear, and the cover contains the meshes, so a replay
    that touches a mesh or leaves the joint limits means a bug in the cover, the model or the proof:
    the motion is then ``unsafe``, ``certified`` false, and the message says what MuJoCo found. An
    executed motion (computed-torque tracking) that touches a mesh withdraws it too: the arm that
    runs it would hit. Shapes the check cannot take are listed, not guessed at.
    """
    try:
        import mujoco  # noqa: F401 -- the check needs it; without it the result says so

        from ..robots.mujoco_check import check_plan
    except ImportError:
        result.mujoco_check = {"ran": False, "reason": "mujoco (the robots extra) is not installed"}
        return
    if getattr(robot, "model_file", None) is None:  # an arm given as an object, not read from a file
        result.mujoco_check = {"ran": False, "reason": "the robot has no model file for MuJoCo to load"}
        return
    t0 = time.perf_counter()
    check = check_plan(robot, world, *result.control_samples(1000.0))
    result.timing["mujoco_check_s"] = time.perf_counter() - t0
    result.mujoco_check = check
    if result.certified and not check["ok"]:
        found = (
            f"the replay on the real meshes reaches {check['min_distance']:.4g} m at {check['where']}, "
            f"{check['joint_limit_violation']:.3g} rad beyond a joint limit, and the executed motion "
            f"{check['executed']['min_distance']:.4g} m at {check['executed']['where']}"
        )
        result.status = "unsafe"
        result.message = (
            f"the certificate is withdrawn: the MuJoCo check contradicts it ({found}); "
            f"the certificate said: {result.message}"
        )
        result.certificate = replace(
            result.certificate, certified=False, reason=f"withdrawn by the MuJoCo check: {found}"
        )


def load_scenario(path, data=None):
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The YAML file; the demonstration's path inside it is relative to its folder.
    data : dict, optional
        The file's content, already parsed (a sweep's variant of it: :func:`read_yaml`
        with some values replaced); ``path`` still locates the demonstration and names errors.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        For any invalid input, with a one-line message naming the file and the field.
    """
    path = Path(path)
    spec = _validate(path, read_yaml(path) if data is None else data)
    robot = None if spec.robot is None else _robot(path, spec.robot)
    T, Y = _demonstration(path, spec.demonstration)
    Y, spec, ik = _joint_task(path, spec, T, Y, robot)
    inputs = (path,) if spec.demonstration.file is None else (path, path.parent / spec.demonstration.file)
    return Scenario(
        path=path,
        problem=_problem(path, spec, T, Y, robot),
        demonstration=(T, Y),
        method=spec.solver.method,
        n_points=spec.solver.n_points,
        time_limit=spec.solver.time_limit,
        inputs=inputs,
        robot=robot,
        ik=ik,
    )


# ---------------------------------------------------------------------------------- building


def _robot(file, spec):
    """The robot model, loaded only for a ``robot:`` scenario (the models are an optional extra)."""
    try:
        from ..robots import load_robot
    except ImportError:
        raise ScenarioError(
            file, "robot: robot models need the optional extra; install it with pip install 'cdmp[robots]'"
        ) from None
    if spec.tool is not None and len(spec.tool) != 3:
        raise ScenarioError(
            file,
            f"robot.tool must have 3 coordinates (the tool point in the flange frame, m), "
            f"got {len(spec.tool)}",
        )
    field = next(f for f in ROBOT_SOURCES if getattr(spec, f) is not None)
    model = getattr(spec, field)
    if model.lower().endswith(ROBOT_SOURCES[field]):
        model = str(file.parent / model)
    elif field != "model":
        raise ScenarioError(
            file,
            f"robot.{field} must be the path of a {' or '.join(ROBOT_SOURCES[field])} file, got {model!r}",
        )
    try:
        given = {
            k: getattr(spec, k) for k in ("lower", "upper", "fixed_joints") if getattr(spec, k) is not None
        }
        return load_robot(model, tool=spec.tool, **given)
    except FieldError as err:
        raise ScenarioError(file, f"robot.{err}") from None
    except (ValueError, OSError) as err:
        raise ScenarioError(file, f"robot.{field}: {err}") from None


def _joint_task(file, spec, T, Y, robot):
    """A robot scenario's Cartesian demonstration (``demonstration.space: cartesian``) and goal
    (``goal: {position: [x, y, z]}``) turned into joint vectors by the IK of the tool point
    (:mod:`cdmp.robots.ik`), inside the joint limits less ``robot.joint_margin``.

    The path's first search starts at ``start`` if given, else at the robot's rest posture, and
    the goal's at the demonstration's last pose. Returns the joint demonstration (n, n_joints), the
    spec with the goal as a joint vector, and the IK's report for the result (None without IK).
    """
    cartesian = spec.demonstration.space == "cartesian"
    position = spec.goal if isinstance(spec.goal, PositionSpec) else None
    if robot is None:
        if spec.demonstration.space == "joint":
            raise ScenarioError(
                file,
                "demonstration.space joint needs a robot: block; without one the samples are the motion's",
            )
        if position is not None:
            raise ScenarioError(
                file,
                "goal.position needs a robot: block; without one the goal is a point (goal: [x, y, ...])",
            )
        return Y, spec, None
    if not cartesian and position is None:
        return Y, spec, None
    from ..robots.ik import IKSolution, ToolIK

    n, tolerance = len(robot.joint_names), spec.demonstration.ik_tolerance
    if cartesian and Y.shape[1] != 3:
        raise ScenarioError(
            file,
            f"demonstration has {Y.shape[1]} coordinates, but a Cartesian one (space: cartesian) is a "
            "tool-point path t,x,y,z (base frame, m)",
        )
    if position is not None and len(position.position) != 3:
        raise ScenarioError(
            file,
            f"goal.position must have 3 coordinates (a tool point in the base frame, m), got "
            f"{len(position.position)}",
        )
    _coordinates(file, "start", spec.start, n)
    margin = 0.0 if spec.robot.joint_margin is None else spec.robot.joint_margin
    # a margin of the wrong size is refused by JointSafeSet, in its words, once the problem is built
    ik = ToolIK(robot, joint_margin=margin if np.size(margin) in (1, n) else 0.0)
    solved, seed = [], spec.start
    if cartesian:
        path = ik.solve(Y, seed, tolerance)
        far = np.flatnonzero(path.error > tolerance)
        if far.size:
            k = int(far[0])
            raise ScenarioError(
                file,
                f"demonstration sample {k} (t = {T[k]:g} s) at {_out_of_reach(Y[k], path.error[k], tolerance)}",
            )
        Y, solved = path.q, [path]
    report = {"samples": len(T) if cartesian else 0, "tolerance": tolerance}
    if position is not None:
        goal = ik.solve([position.position], Y[-1])
        if goal.max_error > tolerance:
            raise ScenarioError(
                file, f"goal.position {_out_of_reach(position.position, goal.max_error, tolerance)}"
            )
        spec = spec.model_copy(update={"goal": goal.q[0].tolist()})
        solved.append(goal)
        report["goal_error"] = goal.max_error
    both = IKSolution(*(np.concatenate([getattr(s, f) for s in solved]) for f in ("q", "error", "at_limit")))
    return Y, spec, {**both.report(), **report}


def _out_of_reach(point, error, tolerance):
    return (
        f"[{', '.join(f'{v:.4g}' for v in point)}] is out of reach: the IK's closest pose inside the "
        f"joint limits puts the tool point {error * 1e3:.1f} mm from it (demonstration.ik_tolerance "
        f"is {tolerance * 1e3:g} mm)"
    )


