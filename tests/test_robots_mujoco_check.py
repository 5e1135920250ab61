"""The independent MuJoCo check on the real meshes, and simulated execution."""

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("trimesh")

from cdmp.robots import load_robot
from cdmp.robots.mujoco_check import check_motion, execute_motion
from cdmp.shapes import NUMPY, Box, HalfSpace, Moving, Sphere


@pytest.fixture(scope="module")
def gen3():
    return load_robot("kinova_gen3")


def reach(q0, q1, duration=1.0, n=101):
    """A minimum-jerk joint motion: t (n,), q, qd, qdd (n, 7)."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    pos, vel, acc = (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
        (60 * s - 180 * s**2 + 120 * s**3) / duration**2,
    )
    dq = np.asarray(q1, float) - np.asarray(q0, float)
    return t, q0 + pos[:, None] * dq, vel[:, None] * dq, acc[:, None] * dq


Q0 = np.zeros(7)
Q1 = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 0.5, 0.0])


def test_motion_through_a_box_is_found_to_penetrate(gen3):
    t, q, _, _ = reach(Q0, Q1)
    middle = gen3.tool_point(NUMPY, q[50])[0]
    report = check_motion(gen3, t, q, [Box(middle, [0.05, 0.05, 0.05])])
    assert report["penetrates"] and not report["ok"]
    assert report["min_distance"] < -0.01
    assert 0.2 < report["where"]["t"] < 0.8


def test_clear_motion_is_not_found_to_penetrate_and_is_replayed_at_1_khz(gen3):
    t, q, _, _ = reach(Q0, Q1)
    report = check_motion(
        gen3, t, q, [Box([1.5, 1.5, 0.2], [0.05, 0.05, 0.05]), Sphere([-0.6, 0.0, 0.5], 0.05)]
    )
    assert report["ok"] and report["min_distance"] > 0
    assert report["rate_hz"] >= 1000 - 1e-6 and report["n_samples"] >= 1000


def test_distance_to_a_table_under_the_base_is_the_gap_below_the_base(gen3):
    t, q, _, _ = reach(Q0, Q0 + 0.1)
    report = check_motion(gen3, t, q, [HalfSpace([0, 0, 1], -0.05)])
    assert report["min_obstacle_distance"] == pytest.approx(0.05, abs=1e-4)
    assert "base" in report["where"]["geoms"][0]


def test_moving_obstacle_is_checked_at_its_time(gen3):
    t, q, _, _ = reach(Q0, Q0, n=2001, duration=2.0)
    top = gen3.tool_point(NUMPY, Q0)[0]
    # a ball that passes through the raised arm's flange at t = 1 s, sideways at 1 m/s
    ball = Moving(Sphere(top + [0, -1.0, 0], 0.04), [0, 1.0, 0])
    report = check_motion(gen3, t, q, [ball])
    assert report["penetrates"] and report["where"]["t"] == pytest.approx(1.0, abs=0.06)
    # a motion that ends before the ball arrives leaves the arm there, and the ball still hits it
    early = check_motion(gen3, t[:900], q[:900], [ball])
    assert early["penetrates"] and early["where"]["t"] == pytest.approx(1.0, abs=0.06)
    assert early["held_until"] > 1.0


def test_ball_that_reaches_the_resting_arm_after_the_motion_is_found(gen3):
    t, q, _, _ = reach(Q0, Q1)
    tool = gen3.tool_point(NUMPY, q[-1])[0]
    # 0.5 m away from the tool at the end of the motion, arriving 2 s later
    ball = Moving(Sphere(tool + [0.0, 0.5, 0.0], 0.03), [0.0, -0.25, 0.0])
    report = check_motion(gen3, t, q, [ball])
    assert report["penetrates"] and not report["ok"]
    assert report["where"]["t"] > t[-1] + 0.5
    assert report["held_until"] > report["where"]["t"]


def test_arm_is_not_held_without_moving_obstacles(gen3):
    t, q, _, _ = reach(Q0, Q1)
    report = check_motion(gen3, t, q, [Box([1.5, 1.5, 0.2], [0.05, 0.05, 0.05])])
    assert report["held_until"] == pytest.approx(t[-1])


def test_joint_limit_violation_is_reported(gen3):
    beyond = Q0.copy()
    beyond[1] = gen3.upper[1] + 0.05
    t, q, _, _ = reach(Q0, beyond)
    report = check_motion(gen3, t, q, [])
    assert report["joint_limit_violation"] == pytest.approx(0.05, abs=1e-6)
    assert report["joint_limit_where"]["joint"] == "Actuator2" and not report["ok"]


def test_panda_folding_into_itself_is_found_in_self_collision():
    panda = load_robot("panda")
    home = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    folded = np.array([0.794, -0.812, -2.660, -3.022, 1.815, 3.424, 0.618])
    t, q, _, _ = reach(home, folded)
    assert check_motion(panda, t[:1], q[:1], [])["min_self_distance"] > 0
    report = check_motion(panda, t, q, [])
    assert report["min_self_distance"] < 0 and report["penetrates"]


def test_executed_motion_tracks_the_reference_and_reports_its_distance(gen3):
    t, q, qd, qdd = reach(Q0, Q1)
    obstacles = [Sphere([0.5, 0.0, 0.4], 0.05)]
    executed = execute_motion(gen3, t, q, qd, qdd, obstacles)
    assert executed["tracking_error_max"] < 1e-3
    planned = check_motion(gen3, t, q, obstacles)
    assert executed["min_distance"] == pytest.approx(planned["min_distance"], abs=2e-3)
    assert executed["q"].shape == (len(executed["t"]), 7)


def test_obstacle_geoms_sit_where_the_shapes_are(gen3):
    """Growing an obstacle by 1 cm brings the arm 1 cm closer, for every supported shape; a
    polytope is checked as the same box."""
    from cdmp.shapes import Capsule, Cylinder, Polytope

    t, q, _, _ = reach(Q0, Q0, n=2)
    c = np.array([0.15, 0.0, 0.6])

    def gap(shape):
        return check_motion(gen3, t, q, [shape])["min_obstacle_distance"]

    for small, big in [
        (Sphere(c, 0.05), Sphere(c, 0.06)),
        (Capsule(c - [0, 0, 0.1], c + [0, 0, 0.1], 0.03), Capsule(c - [0, 0, 0.1], c + [0, 0, 0.1], 0.04)),
        (Cylinder(c - [0, 0.1, 0], c + [0, 0.1, 0], 0.03), Cylinder(c - [0, 0.1, 0], c + [0, 0.1, 0], 0.04)),
        (Box(c, [0.05, 0.05, 0.05]), Box(c - [0.005, 0, 0], [0.055, 0.05, 0.05])),
    ]:
        assert 0 < gap(big) < 0.1
        assert gap(small) - gap(big) == pytest.approx(0.01, abs=2e-4), small.kind
    box = Box(c, [0.05, 0.05, 0.05])
    A = np.vstack([np.eye(3), -np.eye(3)])
    polytope = Polytope(A, np.r_[c + 0.05, -(c - 0.05)])
    assert gap(polytope) == pytest.approx(gap(box), abs=1e-6)


@pytest.mark.parametrize("name", ["kinova_gen3", "panda"])
def test_the_cover_never_claims_more_clearance_than_the_real_meshes(name):
    """For a ball clear of the real links, the cover's distance to it (min over spheres of
    |c_i - o| - r_i - R) is at most MuJoCo's: the cover contains the meshes' surfaces."""
    from cdmp.robots.mujoco_check import Scene

    robot = load_robot(name)
    rng = np.random.default_rng(5)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    Q = rng.uniform(lo, hi, size=(20, 7))
    near = 0
    for q, c in zip(Q, robot.centers(NUMPY, Q)):
        # balls just outside random spheres of the cover, where the cover and the mesh differ
        pick = rng.choice(len(robot.radii), 8, replace=False)
        direction = rng.normal(size=(8, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        balls = c[pick] + (robot.radii[pick] + 0.03 + rng.uniform(0, 0.05, 8))[:, None] * direction
        scene = Scene(robot, [Sphere(o, 0.03) for o in balls], distmax=10.0)
        scene.pose(q, 0.0)
        real = scene.distances()[: scene.n_obstacle_pairs].reshape(-1, len(balls)).min(axis=0)
        cover = (np.linalg.norm(c[:, None] - balls[None], axis=-1) - robot.radii[:, None] - 0.03).min(axis=0)
        clear = real > 0
        assert np.all(cover[clear] <= real[clear] + 1e-6)
        near += np.sum(clear & (real < 0.05))
    assert near > 10  # the comparison is made where it matters, close to the arm


@pytest.mark.parametrize("name", ["kinova_gen3", "panda"])
def test_the_pairs_left_unevaluated_leave_the_least_distances_and_where_they_are_unchanged(name):
    from cdmp.robots.ik import REST
    from cdmp.robots.mujoco_check import Scene, resample

    robot = load_robot(name)
    q0 = np.asarray(REST[name], float)
    q1 = q0 + np.array([0.8, -0.4, 0.5, 0.6, -0.5, 0.4, 0.3])
    # 3001 poses: more than one chunk of _Least
    t, q, _, _ = reach(q0, np.clip(q1, robot.lower, robot.upper), duration=3.0, n=301)
    mid = robot.tool_point(NUMPY, q[150])[0]
    # a box near the middle of the path, a ball crossing it sideways and receding, a floor
    obstacles = [
        Box(mid + [0.06, 0.0, 0.0], [0.03, 0.03, 0.03]),
        Moving(Sphere(mid + [0.0, -0.75, 0.0], 0.03), [0.0, 0.5, 0.0]),
        HalfSpace([0, 0, 1], -0.02),
    ]
    report = check_motion(robot, t, q, obstacles)
    # every pair at every 1 kHz sample
    scene = Scene(robot, obstacles)
    tf, qf = resample(t, q)
    every = np.empty((len(tf), len(scene.pairs)))
    for n in range(len(tf)):
        scene.pose(qf[n], tf[n])
        every[n] = scene.distances()
    # the least distance is on the motion, not on the resting arm the receding ball leaves behind
    assert report["where"]["t"] <= tf[-1]
    k = scene.n_obstacle_pairs
    assert report["min_obstacle_distance"] == every[:, :k].min()
    assert report["min_self_distance"] == every[:, k:].min()
    n, p = np.unravel_index(np.argmin(every), every.shape)
    assert report["min_distance"] == every[n, p]
    assert report["where"] == {"t": float(tf[n]), "geoms": list(scene.pair_name(p))}
