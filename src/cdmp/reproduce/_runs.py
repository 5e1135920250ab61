"""The runs of ``cdmp reproduce``: every method on a scene, measured the same way (see
:mod:`cdmp.reproduce` for the measures)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from .._interp import interpolate
from ..baselines import rollout_cbf_filter, rollout_dynamic_potential, rollout_point_obstacles
from ..metrics import discrete_frechet
from ..plot import LABELS, Trace
from ..scenario import Scenario, load_scenario
from ..shapes import Box, Capsule, Cylinder, Sphere
from ..solvers import solve
from ._paper import SHAPE_METRIC

PLAIN = "plain DMP (nominal)"
"""The DMP without constraints, in the table and the figures."""


@dataclass
class Scene:
    """A loaded experiment and the references its motions are measured against."""

    name: str
    scenario: Scenario
    t_nominal: np.ndarray
    y_nominal: np.ndarray

    @property
    def problem(self):
        return self.scenario.problem

    def demonstration(self):
        T, Y = self.scenario.demonstration
        return Trace("demonstration", LABELS["demonstration"], T - T[0], Y)

    def nominal(self):
        return Trace("nominal", PLAIN, self.t_nominal, self.y_nominal)


@dataclass
class Motion:
    """One method's executed motion in one experiment: what to draw, its row of the table and, for
    a CDMP, its :class:`~cdmp.result.Result`."""

    trace: Trace
    row: dict
    result: object = None


def load_scene(name, path):
    """The scene of experiment ``name`` from its scenario file, with its nominal roll-out."""
    scenario = load_scenario(path)
    pr = scenario.problem
    t, y, _, _ = pr.dmp.rollout(pr.t_end, 1000)
    return Scene(name, scenario, t, y)


def measure(scene, role, method, t, y, **fields):
    """The row of a motion ``y`` (n, d) at times ``t`` (n,), ending at ``problem.t_end``;
    ``fields`` overrides or adds entries (a CDMP's come from its certificate)."""
    pr = scene.problem
    nominal = interpolate(t, scene.t_nominal, scene.y_nominal)
    h = pr.safe_set.h(y, t)
    goal_error = float(np.linalg.norm(y[-1] - pr.dmp.goal))
    from_nominal = float(np.linalg.norm(y - nominal, axis=1).max())
    shape = discrete_frechet(y, scene.scenario.demonstration[1])
    # an arm's path is judged in its joint space, where the nominal DMP's timing means little
    metric = scene.name in SHAPE_METRIC or scene.scenario.robot is not None
    row = {
        "experiment": scene.name,
        "method": method,
        "role": role,
        "certified": None,
        "safe": bool(h.min() >= 0),
        "reached_goal": goal_error <= pr.goal_tol,
        "min_h": float(h.min()),
        "t_min": float(t[np.argmin(h)]),
        "lower_bound": None,
        "deviation": shape if metric else from_nominal,
        "deviation_metric": (
            "discrete Fréchet distance to the demonstration"
            if metric
            else "max distance to the nominal DMP at the same time"
        ),
        "deviation_from_nominal": from_nominal,
        "frechet_to_demonstration": shape,
        "goal_error": goal_error,
        "solve_s": None,
        "time_per_step_s": None,
        "certify_s": None,
        "status": None,
        "n_points": None,
        "repeats": None,
        "max_deviation": None,
        "min_h_at_nodes": None,
        "note": None,
    }
    row.update(fields)
    return Motion(Trace(role, method, t, y), row)


def obstacle_points(safe_set):
    """Points standing for the obstacles to avoid: a sphere's or box's centre, the middle of a
    capsule's or cylinder's axis; shape (k, d). Other shapes have none."""
    points = [
        s.center if isinstance(s, (Sphere, Box)) else 0.5 * (s.a + s.b)
        for s in safe_set.avoid
        if isinstance(s, (Sphere, Box, Capsule, Cylinder))
    ]
    return np.array(points).reshape(len(points), safe_set.dim)


# ---------------------------------------------------------------------------------- the methods
def run_plain(scene):
    return measure(
        scene, "nominal", PLAIN, scene.t_nominal, scene.y_nominal, note="the DMP without any constraint"
    )


def run_point_obstacles(scene):
    pr = scene.problem
    T, Y = scene.scenario.demonstration
    points = obstacle_points(pr.safe_set)
    t0 = time.perf_counter()
    t, y, _ = rollout_point_obstacles(T, Y, points, start=pr.dmp.y0, goal=pr.dmp.goal, t_end=pr.t_end)
    seconds = time.perf_counter() - t0
    return measure(
        scene,
        "potential_points",
        LABELS["potential_points"],
        t,
        y,
        solve_s=seconds,
        time_per_step_s=seconds / (len(t) - 1),
        note=f"{len(points)} point obstacle(s) at the centres of the shapes to avoid",
    )


def run_dynamic_potential(scene):
    pr = scene.problem
    t0 = time.perf_counter()
    t, y, _ = rollout_dynamic_potential(pr.dmp, pr.safe_set, t_end=pr.t_end)
    seconds = time.perf_counter() - t0
    return measure(
        scene,
        "potential_dynamic",
        LABELS["potential_dynamic"],
        t,
        y,
        solve_s=seconds,
        time_per_step_s=seconds / (len(t) - 1),
        note="distance p(x) = h(x, t) of the safe set",
    )


def run_cbf(scene):
    pr = scene.problem
    out = rollout_cbf_filter(pr.dmp, pr.safe_set, gamma=pr.gamma, delta=pr.delta, t_end=pr.t_end)
    steps = len(out.t) - 1
    return measure(
        scene,
        "cbf",
        LABELS["cbf"],
        out.t,
        out.y,
        solve_s=steps * out.qp_time_median,
        time_per_step_s=out.qp_time_median,
        note=f"{steps} steps, {out.interventions} changed by the filter, "
        f"{out.infeasible_steps} with an infeasible QP",
    )


def run_cdmp(scene, method="exact", n_points=None, epsilon=None, repeat=1):
    """Solve the scene's CDMP (``epsilon`` replaces its ``max_deviation``) ``repeat`` times and
    measure it; its ``solve_s`` is the median. A robot scene is solved as ``cdmp solve`` solves
    its scenario (``epsilon`` is not taken), MuJoCo check included."""
    problem = scene.problem if epsilon is None else replace(scene.problem, epsilon=epsilon)
    options = {} if n_points is None else {"n_points": n_points}
    if scene.scenario.robot is not None:  # as `cdmp solve` does: with the MuJoCo check of the motion
        results = [scene.scenario.solve(method, n_points) for _ in range(repeat)]
    else:
        results = [solve(problem, method, **options) for _ in range(repeat)]
    result = results[-1]
    cert, timing = result.certificate, result.timing
    t, y = np.asarray(result.trajectory["t"]), np.asarray(result.trajectory["y"])
    label = (
        f"CDMP ({method}"
        + (f", n = {n_points}" if n_points else "")
        + (f", max_deviation = {epsilon:g} m" if epsilon else "")
        + ")"
    )
    motion = measure(
        scene,
        "collocation" if method == "collocation" else "cdmp",
        label,
        t,
        y,
        certified=result.certified,
        safe=cert.lower_bound >= 0,
        reached_goal=cert.goal_error <= cert.goal_tolerance,
        min_h=cert.min_h,
        lower_bound=cert.lower_bound,
        goal_error=cert.goal_error,
        t_min=cert.t_min,
        solve_s=float(np.median([r.timing["build_s"] + r.timing["solve_s"] for r in results])),
        certify_s=timing["certify_s"],
        repeats=repeat,
        status=result.status,
        n_points=result.solver.get("n_points"),
        max_deviation=epsilon,
        note=result.message,
    )
    row = motion.row
    # the verdict already counts the broken bounds (Problem.violations); its message names them
    # only when the certificate holds, so the note adds them otherwise
    broken = problem.violations(*cert.motion)
    if broken and not cert.certified:
        row["note"] = f"{result.message}; the motion also breaks what was asked: " + "; ".join(broken)
    if method == "collocation":
        nodes = np.linspace(0.0, result.solver["horizon"], n_points)
        row["min_h_at_nodes"] = float(scene.problem.safe_set.h(motion.trace.at(nodes), nodes).min())
        motion = Motion(motion.trace._replace(marks=nodes), row)
    return replace(motion, result=result)


def baselines(scene):
    """(label, task) of the plain DMP and every baseline that applies to the scene."""
    tasks = [("plain DMP", lambda: run_plain(scene))]
    if len(obstacle_points(scene.problem.safe_set)):
        tasks.append(("point-obstacle potential field", lambda: run_point_obstacles(scene)))
    return tasks + [
        ("dynamic potential field", lambda: run_dynamic_potential(scene)),
        ("CBF-QP filter", lambda: run_cbf(scene)),
    ]
