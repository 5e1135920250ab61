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

import csv
import functools
import io
import os
import re
import stat
import time
import typing
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from ..dmp import DMP
from ..errors import FieldError, ScenarioError
from ..joint_safe_set import JointSafeSet
from ..problem import Limits, Problem, ViaPoint
from ..safe_set import SafeSet
from ..shapes import NUMPY, Moving
from ..solvers import solve
from ._errors import _short as _short
from ._errors import _validate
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


MAX_FILE_BYTES = 16 * 2**20
"""Largest input file (scenario or demonstration), 16 MiB: room for :data:`MAX_SAMPLES` samples of a
7-D motion at full precision (about 160 bytes a row), and a bound on what a typo
(``file: /dev/zero`` is refused anyway: only regular files are read) can make cdmp read."""
MAX_YAML_VALUES = 200_000
"""Most values (mappings, lists and scalars, aliases counted as often as they are used) in a
scenario file: it then loads in about a second, and an alias bomb (each level repeating the last
one nine times) is refused before it is expanded. Long demonstrations belong in a CSV file."""
MAX_YAML_DEPTH = 32
"""Deepest nesting of a scenario file (the schema's is 7: ``safe_set.avoid[0].A[i][j]``); a deeper
file is a mistake, and reading it recursively could exhaust Python's stack."""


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


# ---------------------------------------------------------------------------------- reading
def _read_file(path, named_by=None):
    """The bytes of an input file, refused unless it is a regular file of at most
    :data:`MAX_FILE_BYTES` (a pipe would block, a device may never end)."""
    where = f" (named by {named_by})" if named_by else ""
    if "\0" in str(path):
        raise ScenarioError(_short(str(path)), f"is not a file name: it contains a NUL character{where}")
    try:
        # non-blocking: opening a pipe for reading would otherwise wait for a writer
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ScenarioError(path, f"file not found{where}") from None
    except OSError as err:
        raise ScenarioError(path, f"cannot be read ({err.strerror or err}){where}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ScenarioError(path, f"is a folder, not a file{where}")
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError(
                path,
                f"is not a regular file (a device, pipe or socket){where}; cdmp reads regular files only",
            )
        size = info.st_size
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(MAX_FILE_BYTES + 1) if size <= MAX_FILE_BYTES else b""
    except OSError as err:
        raise ScenarioError(path, f"cannot be read ({err.strerror or err}){where}") from None
    finally:
        os.close(fd)
    if size > MAX_FILE_BYTES or len(data) > MAX_FILE_BYTES:
        raise ScenarioError(path, f"is larger than {MAX_FILE_BYTES // 2**20} MiB, the most cdmp reads{where}")
    return data


def _text(path, data, encoding="utf-8"):
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise ScenarioError(path, f"cannot be read: byte {err.start} is not UTF-8 text") from None


_YamlBase = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser is 7 times faster


class _Loader(_YamlBase):
    """Safe YAML that rejects duplicate keys and reads ``1e-3`` as a number (YAML 1.1 wants a dot)."""

    def construct_mapping(self, node, deep=False):
        keys = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, typing.Hashable):
                raise yaml.constructor.ConstructorError(
                    None, None, f"a {type(key).__name__} cannot be a key", key_node.start_mark
                )
            if key in keys:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            keys.add(key)
        return super().construct_mapping(node, deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _check_size(text):
    """Refuse a YAML text with more than :data:`MAX_YAML_VALUES` values once its aliases are
    expanded, or nested deeper than :data:`MAX_YAML_DEPTH`; read as a stream of events, without
    building (or recursing into) anything."""
    anchors, stack, total = {}, [], 0  # anchor -> (values, height); stack of [anchor, values, height]
    for event in yaml.parse(text, Loader=_YamlBase):
        if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            stack.append([event.anchor, 1, 1])
            values, height = 1, 0
            total += 1
        else:
            if isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                anchor, values, height = stack.pop()
                if anchor is not None:
                    anchors[anchor] = (values, height)
            elif isinstance(event, yaml.ScalarEvent):
                values, height = 1, 0
                if event.anchor is not None:
                    anchors[event.anchor] = (1, 0)
                total += 1
            elif isinstance(event, yaml.AliasEvent):
                values, height = anchors.get(event.anchor, (1, 0))
                total += values
            else:
                continue
            if stack:
                stack[-1][1] += values
                stack[-1][2] = max(stack[-1][2], height + 1)
        if total > MAX_YAML_VALUES:
            raise yaml.MarkedYAMLError(
                problem=f"more than {MAX_YAML_VALUES} values (an alias counts as often as it is used)",
                problem_mark=event.start_mark,
            )
        if len(stack) + height > MAX_YAML_DEPTH:
            raise yaml.MarkedYAMLError(
                problem=f"nesting deeper than {MAX_YAML_DEPTH} levels", problem_mark=event.start_mark
            )


def read_yaml(path, needs="at least 'demonstration' and 'safe_set'"):
    """The parsed YAML mapping of a file (a scenario, or a sweep of one), unvalidated.

    Raises
    ------
    ScenarioError
        If the file cannot be read or parsed, or is not a mapping; ``needs`` says what it should
        hold.
    """
    path = Path(path)
    text = _text(path, _read_file(path))
    try:
        _check_size(text)
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
        where = f"line {mark.line + 1} column {mark.column + 1}: " if mark else ""
        what = getattr(err, "problem", None) or str(err)
        raise ScenarioError(path, f"{where}invalid YAML ({what})") from None
    if data is None:
        raise ScenarioError(path, f"is empty; it needs {needs}")
    if not isinstance(data, dict):
        raise ScenarioError(path, f"must be a YAML mapping with {needs}, got {type(data).__name__}")
    return data


def _read_csv(path, named_by):
    """Samples of a CSV demonstration, read once per version of the file (a sweep loads the same
    demonstration for every variant: parsing it was a fifth of a variant's time); read-only."""
    try:
        info = path.stat()
    except (OSError, ValueError):  # missing, unreadable, a NUL in its name
        return _parse_csv(path, named_by)  # its error says why
    return _parsed_csv(str(path), str(path.resolve()), info.st_mtime_ns, info.st_size, named_by)


@functools.lru_cache(maxsize=16)
def _parsed_csv(path, resolved, mtime_ns, size, named_by):
    """:func:`_parse_csv` of ``path`` (as named in errors), cached by what identifies its version."""
    T, Y = _parse_csv(Path(path), named_by)
    T.flags.writeable = Y.flags.writeable = False
    return T, Y


def _parse_csv(path, named_by):
    """Samples of a CSV demonstration; errors name the file and its line ("row") number."""
    text = _text(path, _read_file(path, named_by), "utf-8-sig")
    try:
        rows = [
            (i, row)
            for i, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1)
            if any(c.strip() for c in row)
        ]
    except csv.Error as err:
        raise ScenarioError(path, f"cannot be read as CSV ({_clip(str(err), 80)})") from None
    if not rows:
        raise ScenarioError(path, "is empty; expected a header row 't,x,y,...' and samples")
    line, header = rows[0]
    header = [c.strip() for c in header]
    if header[0] != "t" or len(header) < 2:
        raise ScenarioError(
            path,
            f"row {line} must be a header 't,x,y,...' (time first, then one "
            f"column per coordinate), got {_short(','.join(header))}",
        )
    if len(header) > 1 + MAX_DIMS:
        raise ScenarioError(
            path, f"row {line} has {len(header) - 1} coordinates; a demonstration has at most {MAX_DIMS}"
        )
    if len(rows) - 1 > MAX_SAMPLES:
        raise ScenarioError(
            path, f"has {len(rows) - 1} samples, more than the {MAX_SAMPLES} a demonstration may have"
        )
    for line, row in rows[1:]:
        if len(row) != len(header):
            raise ScenarioError(path, f"row {line} has {len(row)} values, the header has {len(header)}")
    try:
        values = np.array([row for _, row in rows[1:]], dtype=float).reshape(len(rows) - 1, len(header))
    except ValueError:  # cell by cell, to say which one is not a number
        values = np.array(
            [[_number(path, line, header[j], cell) for j, cell in enumerate(row)] for line, row in rows[1:]]
        ).reshape(len(rows) - 1, len(header))
    bad = np.argwhere(~(np.abs(values) <= MAX_ABS))  # also NaN
    if bad.size:
        k, j = bad[0]
        line, cell = rows[k + 1][0], _clip(rows[k + 1][1][j].strip(), 40)
        rule = (
            "is not finite"
            if not np.isfinite(values[k, j])
            else f"is too large (|value| must be <= {MAX_ABS:g})"
        )
        raise ScenarioError(path, f"row {line} column {_short(header[j])}: {cell} {rule}")
    lines = [line for line, _ in rows[1:]]
    _check_samples(values[:, 0], lambda k: (path, f"row {lines[k]}"), (path, "has"))
    return values[:, 0], values[:, 1:]


def _number(path, line, column, cell):
    try:
        return float(cell)
    except ValueError:
        raise ScenarioError(
            path, f"row {line} column {_short(column)}: {_short(cell.strip())} is not a number"
        ) from None


def _clip(text, n):
    return text if len(text) <= n else text[: n - 3] + "..."


def _check_samples(T, where, count_where):
    """At least :data:`MIN_SAMPLES` samples, strictly increasing times; ``where(k)`` locates sample k."""
    if len(T) < MIN_SAMPLES:
        file, field = count_where
        raise ScenarioError(file, f"{field} {len(T)} samples, a demonstration needs at least {MIN_SAMPLES}")
    bad = np.flatnonzero(np.diff(T) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        file, field = where(k)
        raise ScenarioError(
            file,
            f"{field} t = {T[k]:g} is not after the previous t = {T[k - 1]:g} (times must strictly increase)",
        )


def _demonstration(path, spec):
    if spec.file is not None:
        return _read_csv(path.parent / spec.file, f"demonstration.file in {path}")
    T, rows = np.asarray(spec.points.t), spec.points.y
    if len(rows) != len(T):
        raise ScenarioError(path, f"demonstration.points.y has {len(rows)} samples but t has {len(T)}")
    d = len(rows[0]) if rows else 0
    if d > MAX_DIMS:
        raise ScenarioError(
            path, f"demonstration.points.y[0] has {d} coordinates; a demonstration has at most {MAX_DIMS}"
        )
    for k, row in enumerate(rows):
        if len(row) != d or d == 0:
            raise ScenarioError(
                path,
                f"demonstration.points.y[{k}] has {len(row)} coordinates, expected {max(d, 1)} like y[0]",
            )
    _check_samples(T, lambda k: (path, f"demonstration.points.t[{k}]"), (path, "demonstration.points has"))
    return T, np.asarray(rows, dtype=float).reshape(len(T), d)


# ---------------------------------------------------------------------------------- building
def _located(file, base, err, fields=None):
    """A core constructor's ValueError placed at ``base`` of the file: a :class:`FieldError` at its
    field (named as ``fields`` maps it, where the file calls it otherwise), any other after it."""
    if isinstance(err, FieldError):
        field = (fields or {}).get(err.field, err.field)
        return ScenarioError(file, f"{base}.{field} {err.detail}" if base else f"{field} {err.detail}")
    return ScenarioError(file, f"{base}: {err}" if base else str(err))


def _coordinates(file, field, value, d):
    if value is not None and len(value) != d:
        raise ScenarioError(
            file, f"{field} must have {d} coordinates like the demonstration, got {len(value)}"
        )


def _shape(file, field, spec, d, space="the demonstration"):
    fields = set(type(spec).model_fields) - {"type", "velocity"}
    try:
        shape = SHAPES[spec.type](**spec.model_dump(include=fields))
    except ValueError as err:
        raise _located(file, field, err) from None
    if shape.dim != d:
        raise ScenarioError(file, f"{field} is a {shape.dim}-D {spec.type} but {space} is {d}-D")
    if spec.velocity is None:
        return shape
    try:
        return Moving(shape, spec.velocity)
    except ValueError as err:
        raise _located(file, field, err) from None


_PROBLEM_FIELDS = {"gamma": "zbf.gamma", "epsilon": "max_deviation"}
"""The file's names of Problem's arguments (:attr:`FieldError.field`), where they differ."""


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


def _joint_safe_set(file, spec, robot, shapes):
    """The world (obstacles in the base frame) and the tool point's set, composed with the joint
    limits and self collision. ``margin`` applies to every term, ``blend`` to every smooth min."""
    options = spec.safe_set.model_dump(include={"blend"}, exclude_none=True)
    try:
        world = SafeSet(**shapes, **options) if shapes["avoid"] or shapes["stay_inside"] else None
    except ValueError as err:
        raise _located(file, "safe_set", err) from None
    tool = None
    if spec.robot.tool_safe_set is not None:
        groups = {
            group: [
                _shape(file, f"robot.tool_safe_set.{group}[{i}]", s, 3, "the base frame")
                for i, s in enumerate(getattr(spec.robot.tool_safe_set, group))
            ]
            for group in ("avoid", "stay_inside")
        }
        try:
            tool = SafeSet(
                **groups,
                **spec.robot.tool_safe_set.model_dump(include={"blend", "margin"}, exclude_none=True),
            )
        except ValueError as err:
            raise _located(file, "robot.tool_safe_set", err) from None
    margin = 0.0 if spec.robot.joint_margin is None else spec.robot.joint_margin
    try:
        return JointSafeSet(
            robot,
            world=world,
            tool=tool,
            joint_margin=margin,
            self_collision=spec.robot.self_collision,
            **spec.safe_set.model_dump(include={"blend", "margin"}, exclude_none=True),
        )
    except ValueError as err:
        raise _located(
            file, "robot" if getattr(err, "field", None) == "joint_margin" else "safe_set", err
        ) from None


def _within_limits(file, robot, dmp):
    for name, q in (("start", dmp.y0), ("goal", dmp.goal)):
        out = np.flatnonzero((q < robot.lower) | (q > robot.upper))
        if out.size:
            j = int(out[0])
            raise ScenarioError(
                file,
                f"{name}[{j}] = {q[j]:.4g} is outside the limits [{robot.lower[j]:.4g}, "
                f"{robot.upper[j]:.4g}] of joint {robot.joint_names[j]}",
            )


def _problem(file, spec, T, Y, robot=None):
    d = Y.shape[1]
    if robot is not None and d != len(robot.joint_names):
        hint = " (a tool-point path t,x,y,z needs demonstration.space: cartesian)" if d == 3 else ""
        raise ScenarioError(
            file,
            f"demonstration has {d} joint columns but the robot {robot.name} has "
            f"{len(robot.joint_names)} joints ({', '.join(robot.joint_names)}){hint}",
        )
    for field in ("start", "goal"):
        _coordinates(file, field, getattr(spec, field), d)
    for i, v in enumerate(spec.via_points):
        _coordinates(file, f"via_points[{i}].point", v.point, d)
    try:
        dmp = DMP(**spec.dmp.model_dump(exclude_none=True))
    except ValueError as err:
        raise _located(file, "dmp", err) from None
    try:
        dmp = dmp.fit(T, Y)
    except ValueError as err:
        raise ScenarioError(file, f"demonstration: {err}") from None
    try:
        dmp = dmp.with_task(y0=spec.start, goal=spec.goal, tau=spec.tau)
    except ValueError as err:
        raise _located(file, "", err) from None
    space = (3, "the base frame") if robot is not None else (d, "the demonstration")
    shapes = {
        group: [
            _shape(file, f"safe_set.{group}[{i}]", s, *space)
            for i, s in enumerate(getattr(spec.safe_set, group))
        ]
        for group in ("avoid", "stay_inside")
    }
    limits = Limits(spec.limits.max_speed, spec.limits.max_acceleration)
    if robot is not None:
        _within_limits(file, robot, dmp)
        safe = _joint_safe_set(file, spec, robot, shapes)
        # the data sheet's joint limits unless the scenario gives its own
        limits = Limits(
            *(
                mine if mine is not None else sheet
                for mine, sheet in (
                    (limits.max_speed, robot.max_velocity),
                    (limits.max_acceleration, robot.max_acceleration),
                )
            )
        )
    else:
        try:
            safe = SafeSet(
                **shapes, **spec.safe_set.model_dump(include={"blend", "margin"}, exclude_none=True)
            )
        except ValueError as err:
            raise _located(file, "safe_set", err) from None
    try:
        return Problem(
            dmp,
            safe,
            **spec.zbf.model_dump(exclude_none=True),
            epsilon=spec.max_deviation,
            limits=limits,
            via_points=[ViaPoint(v.t, np.asarray(v.point), v.tolerance) for v in spec.via_points],
        )
    except ValueError as err:
        raise _located(file, "", err, _PROBLEM_FIELDS) from None


