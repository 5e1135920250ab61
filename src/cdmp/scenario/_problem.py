"""The :class:`~cdmp.Problem` a validated scenario describes: the DMP fitted to the demonstration
and its task, the shapes, the safe set (a :class:`~cdmp.SafeSet`, or for an arm a
:class:`~cdmp.JointSafeSet` over its joint vectors) and the options. A core constructor's error is
placed at the file's field (:func:`_located`).
"""

from __future__ import annotations

import numpy as np

from ..dmp import DMP
from ..errors import FieldError, ScenarioError
from ..joint_safe_set import JointSafeSet
from ..problem import Limits, Problem, ViaPoint
from ..safe_set import SafeSet
from ..shapes import Moving
from ._spec import SHAPES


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
