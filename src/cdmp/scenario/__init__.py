"""Scenario files: the YAML schema (pydantic) and its translation into a :class:`~cdmp.Problem`.

This is the only package of cdmp that reads files. A scenario names a demonstration (a CSV file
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
there, once; this package only says *where* in the file the offending value is.

The private modules, in the order :func:`load_scenario` passes through them:

* ``_files``   -- reading the files safely (:func:`read_yaml`, the CSV demonstration) and the
  demonstration's samples checked;
* ``_spec``    -- the schema (pydantic models) and the bounds on the sizes of what a file asks for;
* ``_errors``  -- the one-line message of what the schema refuses;
* ``_robot``   -- the arm: its model, the IK of a Cartesian task, the MuJoCo check of a result;
* ``_problem`` -- the :class:`~cdmp.Problem` a validated scenario describes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import FieldError, ScenarioError
from ..problem import Problem
from ..shapes import NUMPY
from ..solvers import solve
from ._errors import _short as _short  # re-exported: the tests cut values by this name
from ._errors import _validate
from ._files import MAX_FILE_BYTES, MAX_YAML_DEPTH, MAX_YAML_VALUES, _demonstration, read_yaml
from ._problem import _problem
from ._robot import _check_in_mujoco, _joint_columns, _joint_task, _robot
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
    "MIN_SAMPLES",
    "MAX_ABS",
    "MAX_FILE_BYTES",
    "MAX_SAMPLES",
    "MAX_DIMS",
    "MAX_SHAPES",
    "MAX_FACES",
    "MAX_VIA_POINTS",
    "MAX_YAML_VALUES",
    "MAX_YAML_DEPTH",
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
                "flange": getattr(self.robot, "flange", None),  # the link the tool is on, for a model's
                "fixed_joints": list(getattr(self.robot, "fixed_joints", ())),  # held at their reference
                "lipschitz": self.problem.safe_set.lipschitz,
            }
            result.trajectory["tool"] = self.robot.tool_point(NUMPY, result.trajectory["y"])
            result.ik = None if self.ik is None else dict(self.ik)
            _check_in_mujoco(result, self.robot, self.problem.safe_set.world)
        return result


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
    T, Y, columns = _demonstration(path, spec.demonstration)
    Y = _joint_columns(path, spec, Y, columns, robot)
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
