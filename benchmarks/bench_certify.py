"""CPU time of the continuous-time certificate and of the exact solver's dense checks, on the
shipped experiments' solutions (each solved once with the exact method, then timed warm).

Prints one row per scene: the certificate's median CPU time over ``--repeats`` calls, its verdict,
samples on the grid and ``h`` evaluations made; and, for the exact method's task on the same
scene, the median CPU time of one dense check (:meth:`Task.margins`) of the solution.

    python benchmarks/bench_certify.py [--repeats N] [SCENARIO ...]
"""

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from cdmp.certify import certify
from cdmp.scenario import load_scenario
from cdmp.solvers.exact import Planner
from cdmp.solvers.exact._exchange import Task
from cdmp.solvers.shared import one_blas_thread

EXPERIMENTS = Path(__file__).resolve().parents[1] / "src" / "cdmp" / "experiments"
SCENES = ("wall.yaml", "fidelity.yaml", "gen3_wall_hop.yaml", "panda_drawing.yaml")


def cpu_median(call, repeats):
    """Median CPU seconds of ``call()`` over ``repeats`` calls (after one untimed call)."""
    call()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        call()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def row(path, repeats):
    """The table row of one scenario file (with one BLAS thread, as the solvers run)."""
    problem = load_scenario(path).problem
    with one_blas_thread(problem):
        return _row(path, problem, repeats)


def _row(path, problem, repeats):
    planner = Planner(problem)
    result = planner.solve()
    dmp = result.dmp
    cert = certify(dmp, problem.safe_set, problem.t_end, goal_tolerance=problem.goal_tol)
    cert_s = cpu_median(
        lambda: certify(dmp, problem.safe_set, problem.t_end, goal_tolerance=problem.goal_tol), repeats
    )
    task = Task(problem, planner.R, planner.coarse)
    check_s = cpu_median(lambda: task.margins(np.asarray(result.zeta)), repeats)
    evaluated = getattr(cert, "n_evaluated", cert.n_samples)
    return (
        f"| {path.name} | {result.status} | {cert.certified} | {cert.lower_bound:.4g} | "
        f"{cert_s * 1e3:.2f} | {cert.n_samples} | {evaluated} | {check_s * 1e3:.2f} |"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", type=Path)
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    paths = args.scenarios or [EXPERIMENTS / s for s in SCENES]
    print(
        "| scene | result | certified | proved h >= | certify CPU ms | samples | h evaluations | dense check CPU ms |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for path in paths:
        print(row(path, args.repeats), flush=True)


if __name__ == "__main__":
    main()
