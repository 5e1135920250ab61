"""The inverse kinematics of the tool point (``cdmp.robots.ik.ToolIK``) against SciPy's bounded
least squares, the drawing's IK before it.

Rows: the Panda's pen along the drawing's rounded rectangle (1001 samples, each search started at
the previous pose), and single targets far from the search's start (the FK of 100 random Gen3
poses inside its limits, each searched from the rest posture). Columns: CPU time per sample (ms,
median of ``--repeat`` runs), the largest and RMS tool-point error (m), the samples at a joint
limit, and the largest joint step between consecutive samples of the path (rad).

    python benchmarks/bench_ik.py [--repeat N]
"""

import argparse
import time

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from cdmp.experiments.make_joint_demonstrations import BOARD, PEN, minimum_jerk, rounded_rectangle
from cdmp.robots import load_robot
from cdmp.robots.ik import REST_WEIGHT, ToolIK, rest_posture
from cdmp.shapes import CASADI, NUMPY

MARGIN = 0.05


def scipy_ik(robot, margin=MARGIN):
    """The drawing's former IK, as ``solve(targets (n, 3), seed) -> q (n, n_joints)``: SciPy's
    trust-region reflective least squares on the tool point (CasADi's exact Jacobian) with a weak
    pull to the rest posture, each sample started at the previous pose."""
    q = ca.SX.sym("q", robot.n_joints)
    p = robot.tool_point(CASADI, q)
    tool = ca.Function("tool", [q], [p, ca.jacobian(p, q)])
    rest, lo, hi = rest_posture(robot), robot.lower + margin, robot.upper - margin
    eye = REST_WEIGHT * np.eye(robot.n_joints)

    def solve(targets, seed):
        poses, v = [], np.clip(seed, lo, hi)
        for y in targets:
            v = least_squares(
                lambda x, y=y: np.r_[np.asarray(tool(x)[0]).ravel() - y, REST_WEIGHT * (x - rest)],
                v,
                jac=lambda x: np.vstack([np.asarray(tool(x)[1]), eye]),
                bounds=(lo, hi),
                xtol=1e-12,
                ftol=1e-12,
            ).x
            poses.append(v)
        return np.array(poses)

    return solve


def row(name, robot, targets, seeds, solve, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        q = solve(targets, seeds)
        times.append((time.process_time() - t0) / len(targets))
    error = np.linalg.norm(robot.tool_point(NUMPY, q) - targets, axis=1)
    lo, hi = robot.lower + MARGIN, robot.upper - MARGIN
    at_limit = int(np.any((q <= lo + 1e-6) | (q >= hi - 1e-6), axis=1).sum())
    step = f"{np.abs(np.diff(q, axis=0)).max():.4f}" if seeds is None else "-"
    print(
        f"| {name} | {1e3 * np.median(times):.2f} | {error.max():.1e} | {np.sqrt(np.mean(error**2)):.1e} "
        f"| {at_limit} | {step} |"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    repeat = parser.parse_args().repeat

    panda = load_robot("panda", tool=PEN)
    t = np.linspace(0.0, 4.0, 1001)
    pen = rounded_rectangle(minimum_jerk(t / 4.0), **BOARD)
    gen3 = load_robot("kinova_gen3")
    rng = np.random.default_rng(0)
    lo, hi = np.nan_to_num(gen3.lower, neginf=-np.pi), np.nan_to_num(gen3.upper, posinf=np.pi)
    reach = gen3.tool_point(NUMPY, rng.uniform(lo + MARGIN, hi - MARGIN, (100, gen3.n_joints)))

    print(
        "| IK, case | ms / sample (CPU) | max error (m) | RMS error (m) | samples at a limit | largest joint step (rad) |"
    )
    print("|---|---|---|---|---|---|")
    ik, ready = ToolIK(panda, MARGIN), rest_posture(panda)
    row("ToolIK, Panda drawing", panda, pen, None, lambda y, _: ik.solve(y, ready).q, repeat)
    scipy = scipy_ik(panda)
    row("SciPy, Panda drawing", panda, pen, None, lambda y, _: scipy(y, ready), repeat)
    ik = ToolIK(gen3, MARGIN)
    rest = rest_posture(gen3)
    singles = np.arange(len(reach))
    row(
        "ToolIK, Gen3 random targets",
        gen3,
        reach,
        singles,
        lambda y, _: np.vstack([ik.solve(p[None], rest).q for p in y]),
        repeat,
    )
    scipy = scipy_ik(gen3)
    row(
        "SciPy, Gen3 random targets",
        gen3,
        reach,
        singles,
        lambda y, _: np.vstack([scipy(p[None], rest) for p in y]),
        repeat,
    )
    t0 = time.process_time()
    ToolIK(panda, MARGIN)
    print(f"\nbuilding ToolIK (its two NLPs) for the Panda: {1e3 * (time.process_time() - t0):.0f} ms CPU")


if __name__ == "__main__":
    main()
