"""The inverse kinematics of the tool point (``cdmp.robots.ik``): it meets points the arm can
reach, keeps inside the joint limits less the margin where it cannot, says how far it stayed
and whether a joint sat at its bound, resolves redundancy by the seed (else the rest posture) and
follows a path continuously. The toy arms (tests/toy_robot.py) stand in where the model does not matter."""

import numpy as np
import pytest
from toy_robot import toy_arm, toy_arm7

from cdmp.robots.ik import ToolIK, rest_posture
from cdmp.shapes import NUMPY


def inside(lower, upper, n, seed=0, margin=0.1):
    lo, hi = np.maximum(lower, -np.pi) + margin, np.minimum(upper, np.pi) - margin
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, len(lo)))


@pytest.mark.parametrize("name", ["kinova_gen3", "panda"])
def test_the_ik_of_a_reachable_tool_point_puts_the_tool_there_to_a_micrometre(name):
    pytest.importorskip("mujoco")
    from cdmp.robots import load_robot

    robot = load_robot(name, tool=[0.0, 0.0, 0.1])
    ik = ToolIK(robot, joint_margin=0.05)
    targets = robot.tool_point(NUMPY, inside(robot.lower, robot.upper, 20))
    for target in targets:  # each searched from the rest posture, most of them far from it
        solution = ik.solve(target[None])
        q = solution.q[0]
        assert np.linalg.norm(robot.tool_point(NUMPY, q[None])[0] - target) <= 1e-6
        assert solution.max_error <= 1e-6
        assert np.all(q >= robot.lower + 0.05) and np.all(q <= robot.upper - 0.05)


def test_a_target_reached_only_outside_the_limits_is_missed_inside_them_and_says_so():
    arm = toy_arm()  # three joints: each reachable point has one pose per elbow sign and base turn
    beyond = np.array([0.4, -0.5, 2.95])  # the elbow past its limit 2.9
    target = arm.tool_point(NUMPY, beyond[None])[0]

    free = toy_arm()
    free.lower, free.upper = np.full(3, -4.0), np.full(3, 4.0)
    unconstrained = ToolIK(free).solve(target[None], seed=beyond - 0.1)
    assert unconstrained.max_error <= 1e-9 and unconstrained.q[0][2] > 2.9

    solution = ToolIK(arm, joint_margin=0.05).solve(target[None], seed=beyond - 0.1)
    q = solution.q[0]
    assert np.all(q >= arm.lower + 0.05) and np.all(q <= arm.upper - 0.05)
    assert solution.at_limit[0] and solution.report()["at_limit"]
    assert q[2] == pytest.approx(arm.upper[2] - 0.05)
    error = np.linalg.norm(arm.tool_point(NUMPY, q[None])[0] - target)
    assert solution.max_error == pytest.approx(error) and error > 1e-3


def test_a_point_out_of_reach_gets_the_closest_pose_and_its_distance():
    arm = toy_arm()  # upper arm 0.4 m and forearm 0.3 m from a shoulder 0.3 m up
    solution = ToolIK(arm).solve([[2.0, 0.0, 0.3]])
    assert solution.max_error == pytest.approx(2.0 - 0.7, abs=1e-6)
    assert not solution.at_limit[0]


def test_of_a_redundant_arms_poses_the_one_nearest_the_seed_is_chosen_else_nearest_the_rest_posture():
    arm = toy_arm7()
    rest = rest_posture(arm)
    assert np.array_equal(rest, np.zeros(7))  # the middle of its limits
    pose = np.array([0.3, 0.5, -0.2, 0.8, 0.1, -0.4, 0.2])
    target = arm.tool_point(NUMPY, pose[None])[0]
    q = ToolIK(arm).solve(target[None]).q[0]  # no seed: the rest posture is the reference
    assert np.linalg.norm(arm.tool_point(NUMPY, q[None])[0] - target) <= 1e-9
    assert np.linalg.norm(q - rest) < np.linalg.norm(pose - rest) - 0.1  # moved along the self-motion
    # a seed that puts the tool there is the pose (a start pose is where a taught path begins)
    np.testing.assert_allclose(ToolIK(arm).solve(target[None], seed=pose).q[0], pose, atol=1e-6)
    # one pose nearest the rest posture (pose's default reference), from any nearby start
    home = arm.tool_point(NUMPY, rest[None])[0]
    np.testing.assert_allclose(ToolIK(arm).pose(home, seed=pose * 0.2)[0], rest, atol=1e-6)


def test_a_path_from_a_start_pose_begins_there_and_moves_the_joints_as_little_as_the_tool():
    arm = toy_arm7()
    start = np.array([0.3, 0.5, -0.2, 0.8, 0.1, -0.4, 0.2])  # far from the rest posture (zero)
    s = np.linspace(0.0, 1.0, 101)[:, None]
    path = arm.tool_point(NUMPY, start[None]) + s * [0.05, -0.05, 0.03]
    solution = ToolIK(arm, joint_margin=0.05).solve(path, seed=start)
    assert solution.max_error <= 1e-9
    np.testing.assert_allclose(solution.q[0], start, atol=1e-6)
    assert np.abs(np.diff(solution.q, axis=0)).max() < 0.02  # the tool moves 0.8 mm a sample
    # back along the path, back to the start: the poses depend on the tool point, not on the way
    back = ToolIK(arm, joint_margin=0.05).solve(path[::-1], seed=start)
    np.testing.assert_allclose(back.q[::-1], solution.q, atol=1e-6)


def test_along_a_path_the_poses_change_as_little_as_the_tool_point_does():
    arm = toy_arm7()
    s = np.linspace(0.0, 1.0, 201)
    circle = np.column_stack(
        [0.4 + 0.1 * np.cos(2 * np.pi * s), 0.1 * np.sin(2 * np.pi * s), np.full_like(s, 0.6)]
    )
    solution = ToolIK(arm, joint_margin=0.05).solve(circle)
    assert solution.max_error <= 1e-9 and solution.rms_error <= solution.max_error
    step = np.abs(np.diff(solution.q, axis=0)).max()
    assert step < 0.05  # the tool moves 3 mm a sample: no jump to another branch of the IK
    np.testing.assert_allclose(solution.q[0], solution.q[-1], atol=1e-6)  # a closed path closes


def test_with_a_tolerance_a_path_stops_at_its_first_sample_out_of_reach():
    arm = toy_arm()
    s = np.linspace(0.0, 1.0, 50)
    path = np.column_stack([0.3 + 0.1 * s, np.zeros_like(s), np.full_like(s, 0.5)])
    path[20:] *= 1000.0  # the rest of the path in millimetres
    solution = ToolIK(arm).solve(path, tolerance=1e-3)
    assert len(solution.q) == len(solution.error) == 21
    assert np.all(solution.error[:20] <= 1e-9) and solution.error[20] > 1.0
    assert len(ToolIK(arm).solve(path[:20], tolerance=1e-3).q) == 20
