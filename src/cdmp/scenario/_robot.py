"""The arm of a ``robot:`` scenario: its model, loaded only then (the models are the optional extra
``cdmp[robots]``); its Cartesian demonstration and goal turned into joint vectors by the IK
(:func:`_joint_task`); and the independent MuJoCo check of a solved motion on the real meshes
(:func:`_check_in_mujoco`).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..errors import FieldError, ScenarioError
from ._problem import _coordinates
from ._spec import ROBOT_SOURCES, PositionSpec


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
    given = {
        k: getattr(spec, k)
        for k in ("lower", "upper", "fixed_joints", "flange")
        if getattr(spec, k) is not None
    }
    if spec.srdf is not None:
        srdf = file.parent / spec.srdf
        if not spec.srdf.lower().endswith(".srdf") or not srdf.is_file():
            raise ScenarioError(
                file, f"robot.srdf must be the path of an existing .srdf file, got {spec.srdf!r}"
            )
        given["srdf"] = srdf
    try:
        return load_robot(model, tool=spec.tool, **given)
    except FieldError as err:
        raise ScenarioError(file, f"robot.{err}") from None
    except (ValueError, OSError) as err:
        raise ScenarioError(file, f"robot.{field}: {err}") from None


def _joint_columns(file, spec, Y, columns, robot):
    """A joint demonstration (n, d) in the robot's joint order. A CSV whose header names every one
    of the arm's joints (as a kinesthetic recording's often does, in its own order, with the
    gripper's held joints beside them) is read by those names; one that names none of them
    (``t,q1,...``) by position, as it stands. Naming only some, naming one twice, or a column
    that is neither an arm joint nor a held one is refused, naming the column."""
    if robot is None or columns is None or spec.demonstration.space == "cartesian":
        return Y
    joints, held = list(robot.joint_names), set(getattr(robot, "fixed_joints", ()))
    named = [c for c in columns if c in joints]
    if not named:
        return Y
    where = f"demonstration.file {spec.demonstration.file}"
    twice = sorted({c for c in named if named.count(c) > 1})
    if twice:
        raise ScenarioError(file, f"{where}: column {twice[0]!r} is given twice")
    missing = [j for j in joints if j not in named]
    if missing:
        raise ScenarioError(
            file,
            f"{where} names joints of {robot.name} but not {', '.join(missing)} (its joints: {', '.join(joints)})",
        )
    other = [c for c in columns if c not in joints and c not in held]
    if other:
        raise ScenarioError(
            file,
            f"{where}: column {other[0]!r} is no joint of {robot.name} (its joints: {', '.join(joints)}"
            + (f"; held: {', '.join(sorted(held))})" if held else ")"),
        )
    return Y[:, [list(columns).index(j) for j in joints]]


def _joint_task(file, spec, T, Y, robot):
    """A robot scenario's Cartesian demonstration (``demonstration.space: cartesian``) and goal
    (``goal: {position: [x, y, z]}``) turned into joint vectors by the IK of the tool point
    (:mod:`cdmp.robots.ik`), inside the joint limits less ``robot.joint_margin`` and the safe set's
    ``margin`` and ``blend``.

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
    margin = np.asarray(margin, float) if np.size(margin) in (1, n) else 0.0
    # h takes the safe set's margin off its joint-limit terms too, and its smooth minimum at most its
    # blend: poses inside the limits less the joint margin alone could start or end outside it (a
    # Gen3 goal the IK put at its limit less the joint margin was refused, at h = -margin)
    inset = margin + sum(getattr(spec.safe_set, f) or 0.0 for f in ("margin", "blend"))
    room = np.asarray(robot.upper, float) - np.asarray(robot.lower, float) - 2 * inset
    # margins that leave a joint no room make the safe set empty: its own check then says so
    ik = ToolIK(robot, joint_margin=inset if not np.any(room <= 0) else margin)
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
