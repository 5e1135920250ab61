"""Time of the independent MuJoCo check (and of execution) of a 3 s arm motion at 1 kHz, and of
the forward kinematics of the sphere cover.

Target (issue 10): the check of a 3 s motion at 1 kHz in at most 1 s. Prints one row per robot
and ``distmax``: pairs checked, medians of 3 runs, the minimum distance found; then the FK table:
numpy batched over 1000 configurations, and one CasADi evaluation of the centres and of their
Jacobian (medians over 1000 configurations).

    python benchmarks/bench_robot_check.py
"""

import time
from functools import partial

import casadi as ca
import numpy as np

from cdmp.robots import load_robot
from cdmp.robots.ik import REST
from cdmp.robots.mujoco_check import check_motion, execute_motion
from cdmp.shapes import CASADI, NUMPY, Box, HalfSpace, Sphere

DURATION = 3.0
OBSTACLES = [
    HalfSpace([0, 0, 1], -0.02),
    Box([0.55, 0.0, 0.25], [0.05, 0.3, 0.25]),
    Sphere([0.0, 0.5, 0.6], 0.08),
]


def motion(robot, start, goal, n=301):
    t = np.linspace(0.0, DURATION, n)
    s = t / DURATION
    pos = 10 * s**3 - 15 * s**4 + 6 * s**5
    vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / DURATION
    acc = (60 * s - 180 * s**2 + 120 * s**3) / DURATION**2
    d = goal - start
    return t, start + pos[:, None] * d, vel[:, None] * d, acc[:, None] * d


def median_time(fn, repeats=3):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def main():
    cases = {
        "kinova_gen3": (np.zeros(7), np.array([0.8, 0.9, 0.0, 1.2, 0.0, 0.8, 0.0])),
        "panda": (
            REST["panda"],
            np.array([0.8, 0.3, 0.0, -1.8, 0.0, 2.0, 0.785]),
        ),
    }
    print(
        f"{'robot':12s} {'distmax':>8s} {'pairs':>6s} {'samples':>8s} {'check s':>8s} "
        f"{'execute s':>9s} {'min dist m':>10s} {'track rad':>10s}"
    )
    for name, (start, goal) in cases.items():
        robot = load_robot(name)
        t, q, qd, qdd = motion(robot, start, goal)
        for distmax in (0.1, 0.05):
            tc, rep = median_time(partial(check_motion, robot, t, q, OBSTACLES, distmax=distmax))
            te, exe = median_time(
                partial(execute_motion, robot, t, q, qd, qdd, OBSTACLES, distmax=distmax), repeats=1
            )
            print(
                f"{name:12s} {distmax:8.2f} {rep['n_pairs']:6d} {rep['n_samples']:8d} {tc:8.3f} "
                f"{te:9.3f} {rep['min_distance']:10.4f} {exe['tracking_error_max']:10.2e}"
            )


def fk_table():
    print(
        f"\n{'robot':12s} {'spheres':>7s} {'SX ops':>7s} {'numpy 1000 q ms':>16s} "
        f"{'casadi us':>10s} {'jacobian us':>12s}"
    )
    for name in ("kinova_gen3", "panda"):
        robot = load_robot(name)
        q = ca.SX.sym("q", robot.n_joints)
        centers = ca.vec(robot.centers(CASADI, q))
        f = ca.Function("f", [q], [centers])
        jac = ca.Function("J", [q], [ca.jacobian(centers, q)])
        Q = np.random.default_rng(0).uniform(-1, 1, (1000, robot.n_joints))
        tn, _ = median_time(partial(robot.centers, NUMPY, Q))
        tf, _ = median_time(partial(f.map(1000), Q.T))
        tj, _ = median_time(partial(jac.map(1000), Q.T))
        print(
            f"{name:12s} {len(robot.radii):7d} {f.n_instructions():7d} {1e3 * tn:16.2f} "
            f"{1e3 * tf:10.1f} {1e3 * tj:12.1f}"
        )


if __name__ == "__main__":
    main()
    fk_table()
