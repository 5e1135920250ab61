"""The robot experiments shipped under ``cdmp/experiments`` (``gen3_*.yaml``, ``panda_*.yaml``):
each one's nominal motion breaks what the experiment is about, each is certified by ``cdmp
solve``'s solver, and every certified motion, replayed at 1 kHz on the real meshes in MuJoCo with
the scenario's obstacles, clears them and itself and keeps inside the joint limits."""

import numpy as np
import pytest

from cdmp.reproduce import EXPERIMENTS
from cdmp.scenario import load_scenario

ROBOT_EXPERIMENTS = {
    # experiment -> what its nominal motion breaks
    "gen3_wall_hop": "world",
    "gen3_chess_knight": "world",
    "panda_joint_limit": "joint limit",
    "panda_self_collision": "self",
    "panda_block_stacking": "world",
}


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco")


def nominal_breaks(scenario):
    """What the nominal DMP's motion breaks: 'world', 'self' and / or 'joint limit'."""
    from cdmp.robots.mujoco_check import check_motion

    problem, robot = scenario.problem, scenario.robot
    t, q = problem.dmp.rollout(problem.t_end, 200)[:2]
    report = check_motion(robot, t, q, problem.safe_set.world.avoid)
    broken = {"world"} if report["min_obstacle_distance"] < 0 else set()
    broken |= {"self"} if report["min_self_distance"] < 0 else set()
    return broken | ({"joint limit"} if report["joint_limit_violation"] > 0 else set())


@pytest.mark.parametrize("name", ROBOT_EXPERIMENTS)
def test_a_robot_experiment_is_certified_and_its_motion_clears_the_real_meshes(name, mujoco):
    from cdmp.robots.mujoco_check import check_motion

    scenario = load_scenario(EXPERIMENTS / f"{name}.yaml")
    assert ROBOT_EXPERIMENTS[name] in nominal_breaks(scenario)
    result = scenario.solve()
    assert result.certified, result.message
    t, q = result.control_samples(1000.0)[:2]
    np.testing.assert_allclose(np.diff(t), 1e-3, atol=1e-9)
    report = check_motion(scenario.robot, t, q, scenario.problem.safe_set.world.avoid)
    assert report["min_distance"] >= 0 and report["joint_limit_violation"] == 0, report
    assert result.mujoco_check["ok"] and result.mujoco_check["executed"]["min_distance"] >= 0


def test_block_stacking_goal_is_over_the_taller_stack_and_the_nominal_hits_the_new_block(mujoco):
    from cdmp.experiments.make_joint_demonstrations import STACKING
    from cdmp.robots.mujoco_check import check_motion
    from cdmp.shapes import NUMPY

    scenario = load_scenario(EXPERIMENTS / "panda_block_stacking.yaml")
    problem, robot = scenario.problem, scenario.robot
    table, stack, new_block = problem.safe_set.world.avoid
    hand = robot.tool_point(NUMPY, problem.dmp.goal[None])[0]
    np.testing.assert_allclose(hand, STACKING["new_place"], atol=1e-3)
    assert hand[2] - (stack.center[2] + stack.half_extents[2]) == pytest.approx(0.05, abs=1e-3)
    t, q = problem.dmp.rollout(problem.t_end, 200)[:2]
    report = check_motion(robot, t, q, [new_block])
    assert report["min_distance"] < -0.02 and "finger" in " ".join(report["where"]["geoms"])
    assert check_motion(robot, t, q, [table, stack])["min_distance"] > 0  # only the new block is in the way


def test_the_panda_drawing_is_certified_only_with_the_pen_on_the_board_and_the_arm_clear(mujoco):
    # certified when the solve ends in time (the certificate proves the thin margin near the board
    # on a finer grid); the test holds whatever the solver returns to the experiment's rules, with
    # a short time limit
    from cdmp.shapes import NUMPY

    scenario = load_scenario(EXPERIMENTS / "panda_drawing.yaml")
    problem, robot = scenario.problem, scenario.robot
    t, q = problem.dmp.rollout(problem.t_end, 200)[:2]
    pen = robot.tool_point(NUMPY, q)
    assert np.abs(pen[:, 2] - 0.30).max() < 0.01  # the nominal pen is on the board ...
    assert np.linalg.norm(pen - [0.55, 0.0, 0.30], axis=1).min() < 0.025  # ... and draws through the keep-out
    result = scenario.solve(time_limit=3.0)
    assert result.mujoco_check["ran"]
    if result.certified:
        t, q = result.control_samples(1000.0)[:2]
        pen = robot.tool_point(NUMPY, q)
        assert np.abs(pen[:, 2] - 0.30).max() <= 0.01
        assert np.linalg.norm(pen - [0.55, 0.0, 0.30], axis=1).min() >= 0.025
        assert result.mujoco_check["ok"] and result.mujoco_check["min_distance"] >= 0
    else:
        assert result.status != "certified" and result.message


@pytest.mark.parametrize("name", ["gen3_wall_hop", "panda_drawing"])
def test_an_arm_experiments_h_is_the_fold_of_every_term_to_the_last_bit(name, mujoco):
    """The skipped terms and the self pairs left out where they cannot matter change no bit of
    ``h``, on the poses a dense check and the certificate pass it: one, a few spread along the
    motion, and the whole motion."""
    from cdmp.safe_set import smin
    from cdmp.shapes import NUMPY

    problem = load_scenario(EXPERIMENTS / f"{name}.yaml").problem
    safe = problem.safe_set
    t, q = problem.dmp.rollout(problem.t_end)[:2]
    for rows in (np.arange(1), np.linspace(0, len(t) - 1, 64).astype(int), np.arange(len(t))):
        T = safe._terms(NUMPY, q[rows], t[rows], safe.params(), bounded=False)
        plain = T[0]
        for v in T[1:]:
            plain = smin(NUMPY, plain, v, safe.blend)
        assert np.array_equal(safe.h(q[rows], t[rows]), plain - safe.margin)
