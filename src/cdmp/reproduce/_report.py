"""The HTML report of ``cdmp reproduce``: one self-contained page (figures embedded as data URIs),
the table of every method on every experiment, and per experiment what the paper claims and what
*this run* measured.

Every statement about the run is generated from the rows of ``summary.json`` (see
:mod:`cdmp.reproduce` for their keys): each claim of the paper is tested by a predicate on the rows
and reported as reproduced or not, followed by the numbers it was judged on.
"""

from __future__ import annotations

import base64
import html
import os

from ._paper import FIDELITY_POINTS, PAPER, ROBOT_TASKS

COLUMNS = [
    ("method", "method"),
    ("certified", "certified"),
    ("safe", "safe"),
    ("reached_goal", "reached goal"),
    ("min_h", "min h (m)"),
    ("lower_bound", "proved h &ge; (m)"),
    ("deviation", "deviation (m)"),
    ("solve_s", "solve (s)"),
    ("time_per_step_s", "per step (s)"),
    ("status", "status"),
]
"""The table's columns: (row key, header)."""

ROBOT_COLUMNS = [
    ("method", "method"),
    ("certified", "certified"),
    ("min_h", "min h (m)"),
    ("lower_bound", "proved h &ge; (m)"),
    ("min_distance", "MuJoCo min distance (m)"),
    ("closest", "closest pair"),
    ("joint_limit_violation", "joint limit violation (rad)"),
    ("executed_min_distance", "executed min distance (m)"),
    ("tracking_error_max", "tracking error (rad)"),
    ("goal_error", "goal error (rad)"),
    ("frechet_to_demonstration", "Fréchet to the demonstration (rad)"),
    ("solve_s", "solve (s)"),
    ("check_s", "MuJoCo check (s)"),
    ("status", "status"),
]
"""The robot experiments' table: the MuJoCo check's numbers on the real meshes per method."""


# ---------------------------------------------------------------------------------- sentences
def _m(x):
    return "n/a" if x is None else f"{x:.3g} m"


def _s(x):
    return "n/a" if x is None else f"{x:.3g} s"


def _speed(ours, theirs):
    """``ours`` against ``theirs`` (seconds) in words: "3.1x faster" or "2x slower"."""
    return f"{theirs / ours:.2g}x faster" if ours <= theirs else f"{ours / theirs:.2g}x slower"


def describe(row):
    """One row in words, e.g. ``CDMP (exact): certified, min h = 0.00057 m (proved >= 0.00029 m),
    reaches the goal, deviation 0.1 m, 0.65 s``."""
    timing = f", {_s(row['solve_s'])}" if row["solve_s"] is not None else ""
    return f"{row['method']}: {_verdict(row)}, {_goal(row, _m)}, deviation {_m(row['deviation'])}{timing}"


def _verdict(row):
    if row["certified"] is None:
        return ("safe" if row["safe"] else "collides") + f" (sampled min h = {_m(row['min_h'])})"
    return (
        "certified" if row["certified"] else f"not certified ({row['status']})"
    ) + f", min h = {_m(row['min_h'])} (proved h >= {_m(row['lower_bound'])})"


def _goal(row, unit):
    return "reaches the goal" if row["reached_goal"] else f"ends {unit(row['goal_error'])} from the goal"


def _one(rows, **match):
    found = [r for r in rows if all(r[k] == v for k, v in match.items())]
    return found[0] if found else None


def _exact(rows):
    return _one(rows, role="cdmp", max_deviation=None)


def _claims(name, rows):
    """(claim, holds) pairs tested on the experiment's rows."""
    plain, exact = _one(rows, role="nominal"), _exact(rows)
    fields = [r for r in rows if r["role"] in ("potential_points", "potential_dynamic")]
    certified = [("the CDMP (exact) is certified safe and reaches the goal", bool(exact["certified"]))]
    if name == "cone":
        return [("the plain DMP leaves the cone", not plain["safe"])] + certified
    if name == "apf":
        return [
            (
                f"every potential-field DMP is trapped or collides ({len(fields)} tried)",
                all(not (r["safe"] and r["reached_goal"]) for r in fields),
            )
        ] + certified
    if name == "runtime":
        coll = sorted((r for r in rows if r["role"] == "collocation"), key=lambda r: r["n_points"])
        return [
            (
                f"collocation takes longer with more points (n = {coll[0]['n_points']}: "
                f"{_s(coll[0]['solve_s'])}, n = {coll[-1]['n_points']}: {_s(coll[-1]['solve_s'])})",
                coll[-1]["solve_s"] > coll[0]["solve_s"],
            )
        ]
    if name == "fidelity":
        coarse, fine = FIDELITY_POINTS
        lo, hi = (_one(rows, role="collocation", n_points=n) for n in (coarse, fine))
        return [
            (
                f"n = {coarse} satisfies the constraints at its nodes "
                f"(min h there = {_m(lo['min_h_at_nodes'])}) "
                f"but collides between them (min h = {_m(lo['min_h'])}), so it is not certified",
                lo["min_h_at_nodes"] >= 0 > lo["min_h"] and not lo["certified"],
            ),
            (f"n = {fine} is certified (proved h >= {_m(hi['lower_bound'])})", bool(hi["certified"])),
        ]
    if name in ("chess", "stack"):
        return [("the plain DMP collides", not plain["safe"])] + certified
    if name.startswith("draw"):
        rivals = [r for r in rows if r["certified"] is None and r["safe"] and r["reached_goal"]]
        keeps = all(exact["deviation"] <= r["deviation"] for r in rivals)
        against = (
            ", ".join(f"{r['method']} {_m(r['deviation'])}" for r in rivals)
            or "no baseline is safe and reaches the goal"
        )
        return certified + [
            (
                f"the CDMP keeps the shape best among the safe motions that reach the goal "
                f"(Fréchet distance {_m(exact['deviation'])}; {against})",
                keeps,
            )
        ]
    raise KeyError(name)


def _family(rows):
    """Sentences on the CDMPs of the drawing for each max_deviation."""
    bounded = [r for r in rows if r["role"] == "cdmp" and r["max_deviation"] is not None]
    free = _exact(rows)
    out = []
    for r in bounded:
        eps, dev = r["max_deviation"], r["deviation_from_nominal"]
        if r["certified"]:
            # the bound binds only if the CDMP without it would break it
            active = "active" if free["deviation_from_nominal"] > eps else "inactive"
            out.append(
                f"max_deviation = {eps:g} m: certified, deviation from the nominal {_m(dev)} "
                f"(the bound is {active}: without it {_m(free['deviation_from_nominal'])})"
            )
        else:
            out.append(f"max_deviation = {eps:g} m: NOT certified: {r['note']}")
    return out


def paragraph(name, rows):
    """HTML of one experiment's text: the paper's claim, what was tested, the measured rows."""
    claims = _claims(name, rows)
    tested = "; ".join(
        f"{text}: <b>{'reproduced' if ok else 'NOT reproduced'}</b>"
        for text, ok in ((html.escape(t), ok) for t, ok in claims)
    )
    details = [describe(r) for r in rows] + (_family(rows) if name.startswith("draw") else [])
    if not any(r["role"] == "potential_points" for r in rows):
        details.append(
            "The point-obstacle potential field does not apply: the scene has no obstacle "
            "to avoid that a point could stand for."
        )
    return (
        f"<p><b>The paper:</b> {html.escape(PAPER[name])}</p>\n"
        f"<p><b>This run:</b> {tested}.</p>\n<ul>"
        + "".join(f"<li>{html.escape(d)}</li>" for d in details)
        + "</ul>\n"
    )


def further(rows):
    """HTML on where cdmp goes beyond the paper: the exact method's timing and the certificate."""
    items = []
    for name in ("runtime", "fidelity"):
        sub = [r for r in rows if r["experiment"] == name]
        if not sub:  # not selected in this run
            continue
        exact = _exact(sub)
        coll = sorted((r for r in sub if r["role"] == "collocation"), key=lambda r: r["n_points"])
        comparisons = ", ".join(
            f"n = {r['n_points']}: {_s(r['solve_s'])} ({'certified' if r['certified'] else 'not certified'}"
            f"; exact {_speed(exact['solve_s'], r['solve_s'])})"
            for r in coll
        )
        items.append(
            f"{name}: the exact method takes {_s(exact['solve_s'])} "
            f"({'certified' if exact['certified'] else 'not certified'}); collocation {comparisons}."
        )
    exacts = [r for r in rows if r["role"] == "cdmp" and r["max_deviation"] is None]
    items.append(
        "Exact method on every experiment: "
        + ", ".join(
            f"{r['experiment']} {_s(r['solve_s'])} ({'certified' if r['certified'] else 'not certified'})"
            for r in exacts
        )
        + "."
    )
    node_safe = [r for r in rows if r["role"] == "collocation" and r["min_h_at_nodes"] >= 0 > r["min_h"]]
    items.append(
        "Continuous-time certificate: every CDMP row states a proved lower bound of h over the "
        "whole motion (and after t_end, by a Lyapunov bound), not a check at the solver's points. "
        + (
            f"{len(node_safe)} collocation solution(s) satisfied h >= 0 at every node and still "
            "left the safe set between nodes: "
            + ", ".join(f"{r['experiment']} n = {r['n_points']} (min h {_m(r['min_h'])})" for r in node_safe)
            + "; the certificate rejected them."
            if node_safe
            else "No collocation solution of this run was safe at its nodes but unsafe between them."
        )
    )
    items.append("The baselines' 'safe' is a check of their sampled motion only: nothing is proved.")
    return "<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>\n"


# ---------------------------------------------------------------------------------- robot arms
def _rad(x):
    return "n/a" if x is None else f"{x:.3g} rad"


def on_meshes(row):
    """What MuJoCo's replay of a motion found on the real meshes, in words."""
    found = []
    if row["min_obstacle_distance"] < 0:
        found.append(f"{-row['min_obstacle_distance']:.3g} m into an obstacle")
    if row["min_self_distance"] < 0:
        found.append(f"{-row['min_self_distance']:.3g} m into itself")
    if row["joint_limit_violation"] > 0:
        found.append(f"{_rad(row['joint_limit_violation'])} past a joint limit")
    closest = f"closest {_m(row['min_distance'])}" + (
        f", {row['closest']}" if row["closest"] else ", the cap"
    )
    return ("; ".join(found) or "clear of every mesh inside the joint limits") + f" ({closest})"


def describe_robot(row):
    """One robot row in words: the sphere model's verdict, then the MuJoCo replay's."""
    timing = f", {_s(row['solve_s'])}" if row["solve_s"] is not None else ""
    executed = (
        f"; executed under computed torque: min distance {_m(row['executed_min_distance'])}, "
        f"tracking error {_rad(row['tracking_error_max'])}"
        if row["executed_min_distance"] is not None
        else ""
    )
    return (
        f"{row['method']}: {_verdict(row)}, {_goal(row, _rad)}, Fréchet distance to the demonstration "
        f"{_rad(row['frechet_to_demonstration'])}{timing}; replayed on the real meshes: {on_meshes(row)}{executed}"
    )


def robot_paragraph(name, rows):
    """HTML of one robot experiment's text: the task, what was tested, the measured rows."""
    plain, cdmp = _one(rows, role="nominal"), _one(rows, role="cdmp")
    claims = [
        (
            f"the plain joint-space DMP leaves the safe set (sampled min h = {_m(plain['min_h'])}; "
            f"on the real meshes {on_meshes(plain)})",
            plain["min_h"] < 0,
        ),
        (
            "the CDMP is certified and its replay and execution on the real meshes are clear inside "
            "the joint limits",
            bool(cdmp["certified"]) and cdmp["clear"],
        ),
    ]
    tested = "; ".join(
        f"{html.escape(t)}: <b>{'reproduced' if ok else 'NOT reproduced'}</b>" for t, ok in claims
    )
    return (
        f"<p><b>The task:</b> {html.escape(ROBOT_TASKS[name])}</p>\n<p><b>This run:</b> {tested}.</p>\n<ul>"
        + "".join(f"<li>{html.escape(describe_robot(r))}</li>" for r in rows)
        + "</ul>\n"
    )


def robot_sections(rows, figures, no_gl, skipped):
    """HTML of the robot experiments: per experiment its film strip, its ``h(t)`` and joints figure
    and its text, then their table; or the one line saying what to install."""
    if skipped:
        return f"<h2>Robot arms</h2>\n<p>{html.escape(skipped)}</p>\n"
    if not figures:
        return ""
    sections = []
    for name, (strip, figure) in figures.items():
        caption = (
            "The arm along the plain joint-space DMP (top) and the CDMP (bottom), rendered by MuJoCo on the real meshes."
            if no_gl[name] is None
            else f"The CDMP's sphere model, drawn by matplotlib without the obstacles: MuJoCo could not render offscreen ({no_gl[name]})."
        )
        sections.append(
            f"<h3>{html.escape(name)}</h3>\n{_img(strip, name + ' film strip')}\n<p>{html.escape(caption)}</p>\n"
            f"{_img(figure, name + ' figure')}\n"
            + robot_paragraph(name, [r for r in rows if r["experiment"] == name])
        )
    return (
        "<h2>Robot arms</h2>\n<p>Planned in joint space on each arm's sphere cover; every motion (the CDMP's "
        "at the control rate, the baselines' at their own samples) replayed at 1 kHz by MuJoCo on the "
        "model's real collision meshes (distances capped at 0.1 m). Deviation: the discrete Fréchet "
        "distance to the demonstration in joint space. Solve: CDMP build + solve; CBF-QP steps x median "
        "time per QP.</p>\n"
        + "".join(sections)
        + "<h3>The robot experiments' table</h3>\n"
        + table(rows, ROBOT_COLUMNS)
    )


# ---------------------------------------------------------------------------------- the page
def _cell(key, value):
    if value is None:
        return "<td class='na'>&ndash;</td>"
    if isinstance(value, bool):
        return f"<td class='{'yes' if value else 'no'}'>{'yes' if value else 'no'}</td>"
    if isinstance(value, float):
        return f"<td>{value:.3g}</td>"
    return f"<td>{html.escape(str(value))}</td>"


def table(rows, columns=COLUMNS):
    """HTML table of all rows, grouped by experiment; a row's note is its tooltip."""
    head = "".join(f"<th>{label}</th>" for _, label in [("experiment", "experiment")] + columns)
    body = "".join(
        f"<tr title='{html.escape(r['note'] or '', quote=True)}'><td>{html.escape(r['experiment'])}</td>"
        + "".join(_cell(k, r[k]) for k, _ in columns)
        + "</tr>\n"
        for r in rows
    )
    return f"<table>\n<tr>{head}</tr>\n{body}</table>\n"


STYLE = """body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em;line-height:1.4}
img{max-width:100%;border:1px solid #ddd}table{border-collapse:collapse;font-size:0.85em}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}
td:nth-child(-n+2),th:nth-child(-n+2){text-align:left}
.yes{color:#1a7f37}.no{color:#c62828;font-weight:bold}.na{color:#999}"""
"""The page's CSS."""


def _img(png, alt):
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    return f"<img alt='{html.escape(alt)}' src='data:image/png;base64,{data}'>"


def write_report(path, rows, figures, seconds, quick, robots=((), {}, {}, None)):
    """Write the report.

    Parameters
    ----------
    path : Path
    rows : list of dict
        The rows of ``summary.json``.
    figures : dict
        Experiment name -> PNG file.
    seconds : float
        Wall time of the run so far.
    quick : bool
    robots : tuple
        The robot experiments': their rows (``robots.json``), experiment name -> (film strip,
        figure) PNG files, name -> why MuJoCo could not render (``None`` if it did), and why they
        were left out of this run (``None`` if they were not).
    """
    sections = [
        f"<h2>{html.escape(name)}</h2>\n{_img(png, name + ' figure')}\n"
        + paragraph(name, [r for r in rows if r["experiment"] == name])
        for name, png in figures.items()
    ]
    run = (
        f"{'Quick' if quick else 'Full'} run (cdmp reproduce{' --quick' if quick else ''}), "
        f"{seconds:.0f} s on {os.cpu_count()} cores. Deviation: max distance to the nominal DMP at "
        "the same time, or, for the drawings, the discrete Fréchet distance to the demonstration. "
        "Solve: CDMP build + solve (certificate excluded); CBF-QP steps x median time per QP; "
        "potential fields the time to simulate the closed loop. Hover a row for its note."
    )
    page = (
        f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'><title>cdmp reproduce</title>"
        f"<style>{STYLE}</style></head><body>\n<h1>cdmp: the CDMP paper's experiments, reproduced</h1>\n"
        f"<p>{html.escape(run)}</p>\n"
        + "".join(sections)
        + (("<h2>Where cdmp goes further</h2>\n" + further(rows)) if rows else "")
        + (("<h2>All methods on all experiments</h2>\n" + table(rows)) if rows else "")
        + robot_sections(*robots)
        + "</body></html>\n"
    )
    path.write_text(page, encoding="utf-8")
