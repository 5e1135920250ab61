"""Whole-arm certified plans of the exact method on the real robot models (issue 10's benchmark):
build + solve + certify in process, and the warm re-plan after the obstacle moves 5 cm.

Targets (issue 10): a plan in at most 150 ms (aim 50 ms) and at least 20x faster than joint-space
collocation with n = 50 in the same run; a warm re-plan in at most 20 ms (median). Scenes: the
shipped experiments ``gen3_wall_hop`` and ``panda_drawing`` (their new obstacle moves: the wall,
the pen's keep-out), and three reaches past boxes. Prints one row per scene: the first plan of
the process (it also builds the CasADi functions of the robot and differentiates them), the
seconds spent waiting for the compiler that a second plan starts (the point functions compiled in
the background, ``cdmp._cache``; 0 when an earlier run left their library in the cache, ``-``
with ``--no-compile``), the median of ``--repeats`` plans each by a new Planner (the functions
kept) with its build / solve / certify parts, SQP iterations and CPU time, the median of the
warm re-plans (four moves of 5 cm, each from the previous solution; wall and CPU time), the slowest one's CPU time (a re-plan whose
previous solution the SQP cannot repair tries the nominal motion next) and how many certified; with
``--collocation`` one collocation plan (n = 50) per scene and the ratio of its total to the exact
plan's. With ``--generated N``, the same re-plans on scenes nobody has seen instead: N per arm (Gen3
and Panda) from the robot audit's generator (``bench_robot_suite.py``: boxes, balls, capsules,
walls, tables, two obstacles, a tool near one; ``--seed``), each planned, planned twice more (the
second plan compiles the terms) and re-planned after its first obstacle moves 5 cm each way, and
the distribution of those re-plans (median, 90th percentile, worst) per arm.

    python benchmarks/bench_arm.py [--repeats N] [--collocation] [--no-compile] [--scenes NAME ...]
    python benchmarks/bench_arm.py --generated N [--seed S]
"""

import argparse
import copy
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import min_jerk_demo

from cdmp import DMP, Problem, SafeSet, solve
from cdmp._cache import finish_compiling
from cdmp.errors import FieldError
from cdmp.joint_safe_set import JointSafeSet
from cdmp.robots import load_robot
from cdmp.robots.ik import REST
from cdmp.scenario import load_scenario
from cdmp.shapes import Box
from cdmp.solvers.exact import Planner

EXPERIMENTS = Path(__file__).resolve().parents[1] / "src" / "cdmp" / "experiments"
GEN3_HOME, PANDA_HOME = REST["kinova_gen3"], REST["panda"]
ACROSS = ([0, 0.05, 0], [0, 0, 0.05], [0, -0.05, 0], [0, 0, -0.05])
"""Moves of the obstacle for the re-plans, in turn (metres, base frame): along y and z."""
ON_BOARD = ([0.05, 0, 0], [0, 0.05, 0], [-0.05, 0, 0], [0, -0.05, 0])
"""Moves of the drawing's keep-out, in the board's plane."""


def scenes():
    """(name, problem, (safe set, index) of the obstacle that moves, its moves): the shipped
    experiments, then three 2 s swings of the base joint across the front of the arm, where the
    nominal motion's cover meets the first obstacle."""
    out = [
        ("gen3 wall hop", load_scenario(EXPERIMENTS / "gen3_wall_hop.yaml").problem, ("world", 1), ACROSS),
        ("panda drawing", load_scenario(EXPERIMENTS / "panda_drawing.yaml").problem, ("tool", 0), ON_BOARD),
    ]
    gen3, panda = load_robot("kinova_gen3"), load_robot("panda")
    swing = np.array([0.6, 0, 0, 0, 0, 0, 0])
    for name, robot, home, obstacles in (
        ("gen3 reach past a box", gen3, GEN3_HOME, [Box([0.5, 0.0, 0.45], [0.03, 0.03, 0.03])]),
        (
            "gen3 over a wall on a table",
            gen3,
            GEN3_HOME,
            [Box([0.42, 0.0, 0.3], [0.1, 0.01, 0.12]), Box([0.5, 0.0, 0.05], [0.25, 0.5, 0.05])],
        ),
        ("panda reach past a box", panda, PANDA_HOME, [Box([0.31, 0.0, 0.455], [0.03, 0.03, 0.03])]),
    ):
        out.append((name, problem(robot, home - swing, home + swing, obstacles, 2.0), ("world", 0), ACROSS))
    return out


def problem(robot, start, goal, obstacles, duration):
    safe = JointSafeSet(
        robot, world=SafeSet(avoid=obstacles, blend=0.005), joint_margin=0.05, blend=0.005, margin=0.005
    )
    return Problem(DMP(n_basis=20).fit(*min_jerk_demo(start, goal, duration=duration)), safe)


def moved(pr, which, offset):
    """The problem's joint safe set with its obstacle ``which = (safe set, index)`` (an avoided
    shape of its world or tool safe set) moved by ``offset``."""
    safe, (name, k) = pr.safe_set, which
    parts = {"world": safe.world, "tool": safe.tool}
    part = parts[name]
    shape = copy.copy(part.avoid[k])
    for point in ("center", "a", "b"):  # a box's or ball's centre, a capsule's or cylinder's ends
        if hasattr(shape, point):
            setattr(shape, point, getattr(shape, point) + np.asarray(offset))
    parts[name] = SafeSet(
        avoid=part.avoid[:k] + [shape] + part.avoid[k + 1 :],
        stay_inside=part.stay_inside,
        blend=part.blend,
        margin=part.margin,
    )
    return JointSafeSet(
        safe.robot,
        joint_margin=safe.joint_margin,
        self_collision=safe.self_collision,
        blend=safe.blend,
        margin=safe.margin,
        **parts,
    )


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def cpu_timed(fn):
    """``fn()`` and the CPU seconds it took: on a shared machine its wall time varies with the load."""
    t0 = time.process_time()
    out = fn()
    return out, time.process_time() - t0


GENERATED_KINDS = ("box", "sphere", "capsule", "wall", "table", "two", "tool")
"""The robot audit's scene kinds with an obstacle to move (``bench_robot_suite.KINDS``)."""


def generated(n, seed, folder):
    """(arm, kind, scene file) of ``n`` generated scenes per arm (Gen3, Panda), written to ``folder``."""
    from bench_robot_suite import Generator, write_scene

    out = []
    for a, arm in enumerate(("kinova_gen3", "panda")):
        generator = Generator(arm, np.random.default_rng([seed, a]))
        for i in range(n):
            kind = GENERATED_KINDS[i % len(GENERATED_KINDS)]
            path = write_scene(generator, kind, Path(folder) / f"{arm}-{i:03d}.yaml")
            if path is not None:
                out.append((arm, kind, path))
    return out


def generated_replans(n, seed):
    """Print each generated scene's re-plans and, per arm, their distribution."""
    print("| scene | kind | first plan | re-plan ms (4 moves) | SQP iterations | certified |")
    print("|---|---|---|---|---|---|", flush=True)
    times = {}
    with tempfile.TemporaryDirectory() as folder:
        for arm, kind, path in generated(n, seed, folder):
            pr = load_scenario(path).problem
            planner = Planner(pr)
            first = planner.solve()
            if not first.certified:
                print(f"| {path.stem} | {kind} | {first.status} | - | - | - |", flush=True)
                continue
            planner.solve()  # the second plan of its terms starts their compiler
            finish_compiling()
            planner.solve()
            spent, iterations, certified = [], [], 0
            for m in ACROSS:
                try:
                    safe = moved(pr, ("world", 0), m)
                    t0 = time.perf_counter()
                    r = planner.solve(safe_set=safe)
                except FieldError:  # the moved obstacle covers the start pose
                    continue
                spent.append(time.perf_counter() - t0)
                iterations.append(r.solver["iterations"])
                certified += r.certified
            times.setdefault(arm, []).extend(spent)
            ms = ", ".join(f"{1e3 * x:.0f}" for x in spent)
            print(
                f"| {path.stem} | {kind} | {1e3 * first.timing['total_s']:.0f} ms | {ms} | {iterations} | "
                f"{certified} / {len(spent)} |",
                flush=True,
            )
    print("\n| arm | re-plans | median ms | p90 ms | worst ms |\n|---|---|---|---|---|")
    for arm, x in times.items():
        x = 1e3 * np.array(x)
        print(f"| {arm} | {x.size} | {np.median(x):.0f} | {np.percentile(x, 90):.0f} | {x.max():.0f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--collocation", action="store_true", help="also time collocation (n = 50)")
    parser.add_argument("--scenes", nargs="*", help="only the scenes whose names start with these")
    parser.add_argument("--no-compile", action="store_true", help="CasADi's virtual machine only")
    parser.add_argument("--generated", type=int, default=0, help="re-plans on N generated scenes per arm")
    parser.add_argument("--seed", type=int, default=0, help="the generated scenes' seed")
    args = parser.parse_args()
    if args.no_compile:
        os.environ["CDMP_COMPILE"] = "0"
    if args.generated:
        return generated_replans(args.generated, args.seed)
    head = (
        "| scene | status | min h mm | iterations | first ms | compile s | plan ms (build/solve/certify) | plan CPU ms "
        "| re-plan ms | re-plan CPU ms | worst re-plan CPU ms | re-plans certified |"
    )
    if args.collocation:
        head += " collocation n=50 ms | ratio |"
    print(head + "\n" + "|---" * (head.count("|") - 1) + "|", flush=True)
    for name, pr, which, moves in scenes():
        if args.scenes and not any(name.startswith(s) for s in args.scenes):
            continue
        first, first_s = timed(lambda pr=pr: solve(pr))
        solve(pr)  # a second plan of its terms starts their compiler
        _, compile_s = timed(finish_compiling)
        compile_s = "-" if args.no_compile else f"{compile_s:.1f}"
        runs, cpu = zip(*(cpu_timed(lambda pr=pr: solve(pr)) for _ in range(args.repeats)))
        total = float(np.median([r.timing["total_s"] for r in runs]))
        parts = "/".join(
            f"{1e3 * np.median([r.timing[k] for r in runs]):.0f}" for k in ("build_s", "solve_s", "certify_s")
        )
        iterations = int(np.median([r.solver["iterations"] for r in runs]))
        planner = Planner(pr)
        planner.solve()
        finish_compiling()
        replans, replan_cpu = [], []
        for m in moves:
            safe = moved(pr, which, m)
            t0 = time.process_time()
            replans.append(timed(lambda p=planner, safe=safe: p.solve(safe_set=safe)))
            replan_cpu.append(time.process_time() - t0)
        replan = float(np.median([s for _, s in replans]))
        certified = sum(r.certified for r, _ in replans)
        row = (
            f"| {name} | {first.status} | {1e3 * first.certificate.min_h:.1f} | {iterations} | "
            f"{1e3 * first_s:.0f} | {compile_s} | {1e3 * total:.0f} ({parts}) | {1e3 * np.median(cpu):.0f} | {1e3 * replan:.0f} | "
            f"{1e3 * np.median(replan_cpu):.0f} | {1e3 * max(replan_cpu):.0f} | {certified} / {len(moves)} |"
        )
        if args.collocation:
            colloc = solve(pr, method="collocation", n_points=50)
            row += f" {1e3 * colloc.timing['total_s']:.0f} ({colloc.status}) | {colloc.timing['total_s'] / total:.0f}x |"
        print(row, flush=True)


if __name__ == "__main__":
    main()
