"""What a user waits for at the command line: whole processes from start to exit (``import cdmp``,
``cdmp --help``, ``cdmp solve`` on the bundled example), and what the solve itself reports; and
an arm experiment solved again and again, as a user who re-runs a scene does.

Each process is started ``--repeat`` times; the table shows the median, the fastest and the
slowest wall time. ``cdmp`` is run as ``python -m cdmp.cli`` with the interpreter running this
script (a console script or a version manager's shim adds its own start-up). Then the Gen3 wall
hop and the Panda drawing are each solved by ``--arm-runs`` ``cdmp solve`` processes in turn
(0: none; they need the ``robots`` extra), in a cache folder of their own that is empty at first,
each run started once the compiler that a run before it started has finished (a term set used by
a second plan, in any process, is compiled: ``cdmp._cache.planned_before``). Run from the
repository:

    python benchmarks/bench_startup.py [--repeat 5] [--arm-runs 4]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "src" / "cdmp"
EXAMPLE = PACKAGE / "examples" / "wall_hop.yaml"
ARMS = [PACKAGE / "experiments" / "gen3_wall_hop.yaml", PACKAGE / "experiments" / "panda_drawing.yaml"]
COMPILER_WAIT = 300.0
"""Seconds a run waits at most for the compiler a run before it started (about 11 s of a core)."""


def wall_times(argv, repeat):
    """Wall seconds of ``repeat`` runs of the process ``argv``, which must exit 0."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return times


def solved_again(runs):
    """Print each arm experiment's ``runs`` ``cdmp solve`` processes in turn, with a cache folder
    of their own, each one started after the compiler of the runs before it has finished."""
    from cdmp._cache import COMPILER_LOCK

    print("\n| arm experiment | run | wall s | timing.total_s | build s | solve s | certified |")
    print("|---|---|---|---|---|---|---|")
    for scene in ARMS:
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, CDMP_CACHE=cache)
            out, lock = Path(cache) / "result.json", Path(cache) / COMPILER_LOCK
            for run in range(1, runs + 1):
                deadline = time.perf_counter() + COMPILER_WAIT
                while lock.exists() and time.perf_counter() < deadline:
                    time.sleep(0.2)
                argv = [sys.executable, "-m", "cdmp.cli", "solve", str(scene), "--out", str(out)]
                t0 = time.perf_counter()
                done = subprocess.run(
                    argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env
                )
                wall = time.perf_counter() - t0
                if done.returncode == 2:  # the robots extra is missing: the command says so
                    print(f"| {scene.stem} | - | {done.stderr.strip()} | | | | |")
                    break
                result = json.loads(out.read_text())
                t = result["timing"]
                print(
                    f"| {scene.stem} | {run} | {wall:.2f} | {t['total_s']:.3f} | {t['build_s']:.3f} | "
                    f"{t['solve_s']:.3f} | {result['certified']} |",
                    flush=True,
                )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument(
        "--arm-runs", type=int, default=4, help="cdmp solve runs per arm experiment (0: none)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        commands = {
            "python -c pass (the interpreter alone)": [sys.executable, "-c", "pass"],
            "python -c 'import cdmp'": [sys.executable, "-c", "import cdmp"],
            "cdmp --help": [sys.executable, "-m", "cdmp.cli", "--help"],
            "cdmp solve wall_hop.yaml (exact)": [
                sys.executable,
                "-m",
                "cdmp.cli",
                "solve",
                str(EXAMPLE),
                "--out",
                str(out),
            ],
        }
        print("| process | median s | min s | max s |")
        print("|---|---|---|---|")
        for name, argv in commands.items():
            times = wall_times(argv, args.repeat)
            print(f"| {name} | {statistics.median(times):.3f} | {min(times):.3f} | {max(times):.3f} |")
        timing = json.loads(out.read_text())["timing"]
    print(
        f"\nthe example's own timing.total_s (last run): {timing['total_s'] * 1e3:.1f} ms "
        f"(build {timing['build_s'] * 1e3:.1f}, solve {timing['solve_s'] * 1e3:.1f}, "
        f"certify {timing['certify_s'] * 1e3:.1f})"
    )
    if args.arm_runs:
        solved_again(args.arm_runs)


if __name__ == "__main__":
    main()
