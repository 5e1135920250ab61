"""The figures of ``cdmp reproduce``: one per experiment, composed from the drawing functions of
:mod:`cdmp.plot`; a robot experiment has two, its film strip and ``h(t)`` with the joints."""

from __future__ import annotations

import numpy as np

from ..plot import (
    COLORS,
    draw_barrier,
    draw_cone_profile,
    draw_family,
    draw_goal_distance,
    draw_lower_bounds,
    draw_runtime,
    plot_experiment,
    shade,
)
from ..shapes import Cone
from ._paper import FIDELITY_POINTS
from ._runs import Motion


def verdict(motion):
    row = motion.row
    if row["certified"] is not None:
        return "certified" if row["certified"] else "NOT certified"
    return ("safe" if row["safe"] else "collides") + (
        ", reaches the goal" if row["reached_goal"] else ", misses the goal"
    )


def _restyle(motion, **fields):
    """The motion with fields of its trace replaced."""
    return Motion(motion.trace._replace(**fields), motion.row)


def _labelled(motions, select=lambda m: True):
    """Traces of the selected motions, labelled with their verdict; CDMPs not certified dashed."""
    return [
        m.trace._replace(
            label=f"{m.trace.label}: {verdict(m)}",
            style={
                **(m.trace.style or {}),
                **(dict(linestyle="--", linewidth=1.4) if m.row["certified"] is False else {}),
            },
        )
        for m in motions
        if select(m)
    ]


def figure_standard(scene, motions, path, text, view=None, panels=()):
    traces = [scene.demonstration()] + _labelled(motions, lambda m: m.row["max_deviation"] is None)
    plot_experiment(scene.problem, traces, f"{scene.name}: {text}", path, panels=panels, view=view)


def figure_cone(scene, motions, path):
    cone = next(s for s in scene.problem.safe_set.stay_inside if isinstance(s, Cone))
    traces = [scene.demonstration()] + _labelled(motions)
    plot_experiment(
        scene.problem,
        traces,
        "cone: stay inside a cone that widens upwards",
        path,
        panels=[lambda ax: draw_cone_profile(ax, cone, scene.problem.safe_set.margin, traces)],
    )


def figure_apf(scene, motions, path):
    traces = [scene.demonstration()] + _labelled(motions)
    plot_experiment(
        scene.problem,
        traces,
        "apf: potential fields against obstacles set around a straight reach",
        path,
        view=(20, -75),
        panels=[lambda ax: draw_goal_distance(ax, scene.problem, traces[1:])],
    )


def figure_runtime(scene, motions, path):
    coll = [m.row for m in motions if m.row["role"] == "collocation"]
    exact = next(m.row for m in motions if m.row["role"] == "cdmp")
    n = [r["n_points"] for r in coll]
    # of the collocation motions, the coarsest with its nodes (where it looks) and the finest
    shown = [
        _restyle(m, marks=None) if m.row["n_points"] == max(n) else m
        for m in motions
        if m.row["role"] != "collocation" or m.row["n_points"] in (min(n), max(n))
    ]
    traces = [scene.demonstration()] + _labelled(shown)
    panels = [
        lambda ax: draw_runtime(
            ax,
            n,
            [r["solve_s"] for r in coll],
            [bool(r["certified"]) for r in coll],
            exact["solve_s"],
            exact["certified"],
        ),
        lambda ax: draw_lower_bounds(
            ax,
            n,
            [r["lower_bound"] for r in coll],
            [bool(r["certified"]) for r in coll],
            exact["lower_bound"],
        ),
    ]
    plot_experiment(
        scene.problem,
        traces,
        f"runtime: the wall hop, solve time against collocation points (median of {exact['repeats']} solves)",
        path,
        panels=panels,
        barrier=False,
    )


def figure_fidelity(scene, motions, path):
    coarse, _ = FIDELITY_POINTS
    shown = [
        m
        if m.row["role"] != "collocation"
        else _restyle(m, marks=None, style=dict(linestyle="-", linewidth=1.4))
        if m.row["n_points"] != coarse
        else _restyle(m, style=dict(linewidth=1.6))
        for m in motions
        if m.row["role"] in ("nominal", "cdmp", "collocation")
    ]
    traces = [scene.demonstration()] + _labelled(shown)
    t_close = next(m.row for m in motions if m.row["role"] == "cdmp")["t_min"]

    def zoom(ax):
        draw_barrier(
            ax,
            scene.problem,
            traces,
            xlim=(t_close - 0.4, t_close + 0.4),
            ylim=(-0.03, 0.06),
            title="barrier function near the ball",
        )

    plot_experiment(
        scene.problem,
        traces,
        f"fidelity: collocation with n = {coarse} points steps into the ball between its nodes (dots)",
        path,
        view=(55, -80),
        panels=[zoom],
    )


def figure_draw(scene, motions, path):
    family = sorted(
        (m for m in motions if m.row["role"] == "cdmp"),
        key=lambda m: -np.inf if m.row["max_deviation"] is None else -m.row["max_deviation"],
    )
    epsilons = [m.row["max_deviation"] for m in family]
    traces = _labelled(
        [
            _restyle(
                m,
                label="CDMP, "
                + ("no max_deviation" if eps is None else f"max_deviation = {eps:g} m")
                + f" (deviates {m.row['deviation_from_nominal']:.3f} m)",
                style=dict(color=shade("cdmp", k, len(family)), linewidth=2.6 - 0.5 * k),
            )
            for k, (m, eps) in enumerate(zip(family, epsilons))
        ]
    )
    nominal = scene.nominal()
    figure_standard(
        scene,
        motions,
        path,
        "drawing around keep-out sets",
        panels=[lambda ax: draw_family(ax, scene.problem.safe_set, nominal, traces, epsilons)],
    )


FIGURES = {
    "cone": figure_cone,
    "apf": figure_apf,
    "runtime": figure_runtime,
    "fidelity": figure_fidelity,
    "chess": lambda s, m, p: figure_standard(s, m, p, "knight move past a new piece", view=(25, -40)),
    "draw_rectangle": figure_draw,
    "draw_triangle": figure_draw,
    "stack": lambda s, m, p: figure_standard(s, m, p, "pick and place past a new box", view=(25, -70)),
}
"""Experiment name -> the function that draws its figure from ``(scene, motions, path)``."""


# ---------------------------------------------------------------------------------- robot arms
def _moving(scene, motion):
    """The samples of a motion up to ``tau``: the frames along it, not its rest at the goal."""
    keep = motion.trace.t <= scene.problem.dmp.tau
    return motion.trace.t[keep], motion.trace.y[keep]


CAMERA = dict(distance=1.7, azimuth=135.0, elevation=-25.0, lookat=(0.35, 0.0, 0.3))
"""The film strips' camera: the arm and the table in front of it, seen from the front left."""


def film_strips(scene, motions, path):
    """The arm along the nominal motion (top) and the CDMP's (bottom) among the obstacles, rendered
    by MuJoCo on the real meshes; where no OpenGL is, the CDMP's sphere model drawn by matplotlib
    (without the obstacles). Returns ``None``, or why MuJoCo could not render."""
    import matplotlib.image

    from ..robots.mujoco_check import world_obstacles
    from ..robots.render import film_strip, sphere_strip

    robot, obstacles = scene.scenario.robot, world_obstacles(scene.problem.safe_set.world)[0]
    shown = [m for m in motions if m.row["role"] in ("nominal", "cdmp")]
    try:
        strips = [film_strip(robot, *_moving(scene, m), obstacles, **CAMERA) for m in shown]
    except Exception as err:  # noqa: BLE001 -- MuJoCo's GL back ends fail in many ways (no libEGL, no display...)
        sphere_strip(robot, *_moving(scene, shown[-1]), path)
        return " ".join(f"{type(err).__name__}: {err}".split())
    matplotlib.image.imsave(path, np.concatenate(strips, axis=0))
    return None


def figure_robot(scene, motions, path):
    """``h(t)`` of every method, and each one's joints against their limits."""
    from matplotlib.figure import Figure

    robot, safe_set = scene.scenario.robot, scene.problem.safe_set
    fig = Figure(figsize=(4.2 * (1 + len(motions)), 3.8), layout="constrained")
    ax_h, *ax_q = fig.subplots(1, 1 + len(motions), sharey=False)
    limited = np.flatnonzero(np.isfinite(robot.lower) & np.isfinite(robot.upper))
    span = robot.upper[limited] - robot.lower[limited]
    for m, ax in zip(motions, ax_q):
        t, q = m.trace.t, m.trace.y
        ax_h.plot(t, safe_set.h(q, t), **{**m.trace.line(), "label": f"{m.trace.label}: {verdict(m)}"})
        for k, j in enumerate(limited):
            ax.plot(
                t, (q[:, j] - robot.lower[j]) / span[k], color=f"C{k}", lw=1.2, label=robot.joint_names[j]
            )
        ax.axhspan(1.0, 1.05, color="r", alpha=0.2)
        ax.axhspan(-0.05, 0.0, color="r", alpha=0.2)
        ax.set(
            xlabel="t (s)",
            ylabel="(q - lower) / (upper - lower)",
            ylim=(-0.05, 1.05),
            title=f"joints against their limits:\n{m.trace.label}",
        )
        ax.title.set_color(COLORS[m.row["role"]])
    ax_q[0].legend(fontsize=7, ncol=2)
    ax_h.axhline(0.0, color="k", lw=0.8)
    ax_h.set(xlabel="t (s)", ylabel="h (m, sphere model)", title=f"{scene.name}: safe-set value")
    ax_h.legend(fontsize=7)
    fig.savefig(path, dpi=100)
