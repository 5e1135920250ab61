"""Collocation (the paper's) against the exact method, in one process, on the wall hop and on a
sphere on the path; the exact method's time against its number of constraint points; warm
re-planning after the goal moves by 5 cm; and both methods again with a new ``cdmp solve``
process per run.

Every number is the median of ``--repeat`` runs (in one process after one warm-up run). Run from
the repository:

    python benchmarks/bench_solvers.py [--repeat 5] [--quick]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import cdmp
from cdmp.scenario import load_scenario
from cdmp.solvers import collocation, exact

HERE = Path(cdmp.__file__).resolve().parent / "experiments"
SCENES = {"wall hop": HERE / "wall.yaml", "sphere on path": HERE / "fidelity.yaml"}


def median_run(run, repeat):
    """Median timing and the last result of ``repeat`` runs after a warm-up, and every run's
    ``total_s``."""
    run()
    results = [run() for _ in range(repeat)]
    keys = ("build_s", "solve_s", "certify_s", "total_s")
    timing = {k: statistics.median(r.timing[k] for r in results) for k in keys}
    return timing, results[-1], [r.timing["total_s"] for r in results]


def spread(seconds):
    """``median | p90 | worst`` of durations in seconds, as table cells in ms."""
    ms = np.asarray(seconds) * 1e3
    return f"{np.median(ms):.1f} | {np.percentile(ms, 90):.1f} | {ms.max():.1f}"


def row(scene, method, timing, r):
    return (
        f"| {scene} | {method} | {timing['build_s'] * 1e3:.1f} | {timing['solve_s'] * 1e3:.1f} | "
        f"{timing['certify_s'] * 1e3:.1f} | {timing['total_s'] * 1e3:.1f} | "
        f"{r.solver['iterations']} | {r.solver['n_points']} | {r.certified} | "
        f"{r.certificate.min_h:.4f} |"
    )


def compare(repeat, quick):
    print(
        "| scene | method | build ms | solve ms | certify ms | total ms | iterations | points | "
        "certified | min h |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    ratios, spreads = {}, {}
    for scene, path in SCENES.items():
        problem = load_scenario(path).problem
        totals = {}
        for n in (10, 50) if quick else (10, 25, 50, 100, 200):
            timing, r, _ = median_run(
                lambda problem=problem, n=n: collocation.solve(problem, n_points=n), repeat
            )
            totals[n] = timing["total_s"]
            print(row(scene, f"collocation n={n}", timing, r))
        # the exact method is cheap: more runs, for its 90th percentile
        timing, r, spreads[scene] = median_run(lambda problem=problem: exact.solve(problem), 4 * repeat)
        print(row(scene, "exact", timing, r))
        ratios[scene] = totals[50] / timing["total_s"]
    print()
    for scene, q in ratios.items():
        print(f"{scene}: collocation n=50 total / exact total = {q:.1f}x")
    print("\n| scene | exact in one process: median ms | p90 ms | worst ms |")
    print("|---|---|---|---|")
    for scene, totals in spreads.items():
        print(f"| {scene} | {spread(totals)} |")


def scaling(repeat, quick):
    problem = load_scenario(SCENES["sphere on path"]).problem
    counts = (100, 300, 1000) if quick else (100, 300, 1000, 3000, 10000)
    print("\n| constraint points | exact total ms | solve ms | iterations |")
    print("|---|---|---|---|")
    times = []
    for n in counts:
        timing, r, _ = median_run(lambda n=n: exact.solve(problem, n_points=n), repeat)
        times.append(timing["total_s"])
        print(
            f"| {r.solver['n_points']} | {timing['total_s'] * 1e3:.1f} | "
            f"{timing['solve_s'] * 1e3:.1f} | {r.solver['iterations']} |"
        )
    slope = np.polyfit(np.log(counts), np.log(times), 1)[0]
    print(f"fitted exponent: total time ~ points^{slope:.2f}")


def fresh_processes(repeat):
    """``cdmp solve`` in a new process per run, as a user (or a checker) calls it: the result's
    ``timing.total_s`` then also carries each process's first-call costs (no sensitivities cached,
    nothing warmed up)."""
    print(
        "\n| scene | new process per run: collocation n=50 total ms | exact total ms: median | p90 | "
        "worst | ratio of medians |"
    )
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        for scene, path in SCENES.items():
            runs = {}
            for method in (["--method", "collocation", "--points", "50"], ["--method", "exact"]):
                runs[method[1]] = []
                for _ in range(repeat):
                    subprocess.run(
                        ["cdmp", "solve", str(path), "--out", str(out), *method],
                        check=False,
                        capture_output=True,
                    )
                    runs[method[1]].append(json.loads(out.read_text())["timing"]["total_s"])
            c, e = statistics.median(runs["collocation"]), statistics.median(runs["exact"])
            print(f"| {scene} | {c * 1e3:.1f} | {spread(runs['exact'])} | {c / e:.1f}x |")


def replanning(repeat):
    print("\n| scene | re-plan after a 5 cm goal shift: median ms | p90 ms | worst ms | certified |")
    print("|---|---|---|---|---|")
    for scene, path in SCENES.items():
        problem = load_scenario(path).problem
        planner = exact.Planner(problem)
        planner.solve()
        goal = problem.dmp.goal
        times, ok = [], True
        for k in range(max(repeat, 5) * 2):
            shift = np.zeros_like(goal)
            shift[1] = 0.05 if k % 2 == 0 else 0.0
            t0 = time.perf_counter()
            r = planner.solve(goal=goal + shift)
            times.append(time.perf_counter() - t0)
            ok &= r.certified
        print(f"| {scene} | {spread(times)} | {ok} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="fewer grid sizes")
    args = parser.parse_args()
    compare(args.repeat, args.quick)
    scaling(args.repeat, args.quick)
    replanning(args.repeat)
    fresh_processes(args.repeat)


if __name__ == "__main__":
    main()
