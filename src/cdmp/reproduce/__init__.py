"""``cdmp reproduce``: the CDMP paper's experiments, run again with the baselines, and measured.

Each experiment is a scenario file of :data:`EXPERIMENTS`, installed with the package (cone,
potential-field trap, wall hop for the runtime, fidelity, chess, two drawings, stacking); its run
settings are in ``_paper``. On each, the CDMP and the baselines of :mod:`cdmp.baselines` are run
(``_runs``), and every executed motion is measured the same way:

* ``min_h`` -- a CDMP's from its certificate (smallest sampled ``h``; ``lower_bound`` is what was
  proved between the samples); a baseline's is the smallest ``h`` of its own simulated motion;
* ``safe`` -- a CDMP: the proved lower bound is ``>= 0``; a baseline: ``min_h >= 0`` (sampled only);
* ``reached_goal`` -- ``|y(t_end) - g| <= problem.goal_tol``;
* ``deviation`` -- the largest distance to the nominal DMP roll-out at the same time or, for the
  drawings, the shape metric :func:`discrete_frechet` to the demonstration;
* ``solve_s`` -- the time to compute the motion: a CDMP's build and solve (its certificate is
  ``certify_s``); the CBF-QP filter's steps x median time per QP (``time_per_step_s``); a potential
  field's wall time of simulating the closed loop; none for the plain DMP.

A CDMP asked to keep ``max_deviation`` is ``certified`` in the table only if its result is: the
certificate proves it safe *and* :meth:`Problem.violations` finds every requested bound kept.

The robot experiments (:data:`ROBOT_SCENARIOS`, issue #10) run when the ``robots`` extra is
installed: the plain joint-space DMP, the CBF-QP filter on the same sphere model and the CDMP,
each replayed on the real meshes by MuJoCo (``_robots``, which adds the check's numbers to the
rows); ``quick`` runs only the block stacking of them.

Writes ``DIR/<experiment>.png`` (``_figures``; a robot experiment's ``h(t)`` and joints, and its
film strip ``DIR/<experiment>_strip.png``), ``DIR/summary.json`` (a list of rows of the point
experiments), ``DIR/robots.json`` (the robot experiments' rows, when they ran) and
``DIR/report.html`` (``_report``), with one progress line per step on stderr.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..metrics import discrete_frechet
from ..scenario import ScenarioError
from ._figures import FIGURES, figure_robot, film_strips, verdict
from ._paper import (
    FIDELITY_POINTS,
    MAX_DEVIATIONS,
    ROBOT_QUICK,
    ROBOT_SCENARIOS,
    ROBOTS_EXTRA,
    RUNTIME_POINTS,
    RUNTIME_REPEATS,
    SCENARIOS,
    SHAPE_METRIC,
)
from ._report import write_report
from ._robots import robot_tasks, robots_missing
from ._runs import baselines, load_scene, run_cdmp

__all__ = ["main", "experiments_folder", "selected", "EXPERIMENTS", "ROBOT_SCENARIOS", "discrete_frechet"]


def plan(scenes, quick):
    """The steps of the run: (experiment, label, task returning a Motion)."""
    steps = []
    for name, scene in scenes.items():
        repeat = RUNTIME_REPEATS[quick] if name == "runtime" else 1
        tasks = baselines(scene) + [("CDMP exact", lambda s=scene, r=repeat: run_cdmp(s, repeat=r))]
        grids = {"runtime": RUNTIME_POINTS[quick], "fidelity": FIDELITY_POINTS}.get(name, ())
        tasks += [
            (f"collocation n = {n}", lambda s=scene, n=n, r=repeat: run_cdmp(s, "collocation", n, repeat=r))
            for n in grids
        ]
        if name in SHAPE_METRIC:
            tasks += [
                (f"CDMP exact, max_deviation = {eps:g} m", lambda eps=eps, s=scene: run_cdmp(s, epsilon=eps))
                for eps in MAX_DEVIATIONS[quick][name]
                if eps is not None
            ]
        steps += [(name, label, task) for label, task in tasks]
    return steps


class _Progress:
    """One line per finished step on stderr: ``[k/n] elapsed  what: outcome``."""

    def __init__(self, total):
        self.total, self.k, self.start = total, 0, time.perf_counter()

    def done(self, what):
        self.k += 1
        print(
            f"cdmp reproduce [{self.k:>{len(str(self.total))}}/{self.total}] "
            f"{time.perf_counter() - self.start:6.1f} s  {what}",
            file=sys.stderr,
            flush=True,
        )


EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
"""The experiments' scenario files and demonstrations, installed with the package."""


def experiments_folder(folder=None, names=None):
    """The folder of the experiments' scenario files: ``folder``, else :data:`EXPERIMENTS`; it must
    hold those of ``names`` (default: the point experiments)."""
    folder = EXPERIMENTS if folder is None else Path(folder)
    files = [{**SCENARIOS, **ROBOT_SCENARIOS}[n] for n in (SCENARIOS if names is None else names)]
    if not all((folder / f).is_file() for f in files):
        raise ScenarioError(folder, f"does not hold the experiments' scenario files ({', '.join(files)})")
    return folder


def selected(only=None, quick=False):
    """The experiments to run: ``only`` (names of :data:`SCENARIOS` or :data:`ROBOT_SCENARIOS`),
    else all of them, the robot ones only where the ``robots`` extra is installed (with ``quick``
    only :data:`ROBOT_QUICK`).

    Returns
    -------
    points, robots : list of str
    skipped : str or None
        Why the robot experiments were left out, in one line.
    """
    missing = robots_missing()
    if only is None:
        skipped = f"The robot experiments need {', '.join(missing)}: {ROBOTS_EXTRA}." if missing else None
        return list(SCENARIOS), [] if missing else list(ROBOT_QUICK if quick else ROBOT_SCENARIOS), skipped
    for name in only:
        if name not in SCENARIOS and name not in ROBOT_SCENARIOS:
            raise ScenarioError(
                "--only",
                f"{name!r} is not an experiment; they are {', '.join([*SCENARIOS, *ROBOT_SCENARIOS])}",
            )
        if name in ROBOT_SCENARIOS and missing:
            raise ScenarioError(
                "--only", f"{name} is a robot experiment, which needs {', '.join(missing)}: {ROBOTS_EXTRA}"
            )
    return [n for n in SCENARIOS if n in only], [n for n in ROBOT_SCENARIOS if n in only], None


def main(out, quick=False, experiments=None, only=None):
    """Run the experiments and write figures, ``summary.json``, ``robots.json`` and ``report.html``
    into ``out``.

    Parameters
    ----------
    out : Path
        Output folder, created if needed.
    quick : bool
        A smaller run, for tests: fewer collocation grids and deviation bounds, and of the robot
        experiments only the block stacking.
    experiments : Path, optional
        Folder of the scenario files, see :func:`experiments_folder`.
    only : list of str, optional
        The experiments to run, see :func:`selected`.

    Returns
    -------
    int
        0 (every step ran; what the experiments show is in the report).
    """
    start = time.perf_counter()
    points, robots, skipped = selected(only, quick)
    folder = experiments_folder(experiments, points + robots)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ScenarioError(out, f"cannot be created ({err.strerror or err})") from None
    scenes = {name: load_scene(name, folder / SCENARIOS[name]) for name in points}
    arms = {name: load_scene(name, folder / ROBOT_SCENARIOS[name]) for name in robots}
    steps = plan(scenes, quick) + [
        (name, label, task) for name, s in arms.items() for label, task in robot_tasks(s)
    ]
    progress = _Progress(len(steps) + len(scenes) + 2 * len(arms) + 1)
    if skipped:
        print(f"cdmp reproduce: {skipped}", file=sys.stderr, flush=True)
    motions = {name: [] for name in [*scenes, *arms]}
    for name, label, task in steps:
        motion = task()
        motions[name].append(motion)
        progress.done(f"{name}: {label}: {verdict(motion)}")
    figures = {}
    for name in scenes:
        figures[name] = out / f"{name}.png"
        FIGURES[name](scenes[name], motions[name], figures[name])
        progress.done(f"figure {figures[name]}")
    robot_figures, no_gl = {}, {}
    for name, scene in arms.items():
        robot_figures[name] = (out / f"{name}_strip.png", out / f"{name}.png")
        no_gl[name] = film_strips(scene, motions[name], robot_figures[name][0])
        progress.done(
            f"film strip {robot_figures[name][0]}"
            + (f" (sphere model: {no_gl[name]})" if no_gl[name] else "")
        )
        figure_robot(scene, motions[name], robot_figures[name][1])
        progress.done(f"figure {robot_figures[name][1]}")
    rows = [m.row for name in scenes for m in motions[name]]
    robot_rows = [m.row for name in arms for m in motions[name]]
    (out / "summary.json").write_text(json.dumps(rows, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    if arms:
        (out / "robots.json").write_text(
            json.dumps(robot_rows, indent=1, allow_nan=False) + "\n", encoding="utf-8"
        )
    write_report(
        out / "report.html",
        rows,
        figures,
        time.perf_counter() - start,
        quick,
        (robot_rows, robot_figures, no_gl, skipped),
    )
    progress.done(f"{out / 'summary.json'}{' and robots.json' if arms else ''} and {out / 'report.html'}")
    return 0
