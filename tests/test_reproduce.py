"""Specification of ``cdmp reproduce``: the paper's experiments, their figures, table and report.

One ``cdmp reproduce --quick`` run (module fixture, about 45 s: the point experiments and the
block stacking arm) feeds every test of its outputs; the shape metric has tests of its own.
"""

import itertools
import json
import math
import os
import re
import shutil
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cdmp.metrics import discrete_frechet
from cdmp.reproduce import ROBOT_SCENARIOS, SCENARIOS, experiments_folder, main, selected
from cdmp.reproduce._report import robot_sections
from cdmp.reproduce._robots import robots_missing
from cdmp.scenario import ScenarioError

REPO = Path(__file__).resolve().parents[1]
FIGURES = ("cone", "apf", "runtime", "fidelity", "chess", "draw", "stack")
KEYS = {"experiment", "method", "certified", "safe", "reached_goal", "min_h", "deviation", "solve_s"}
BASELINES = {"nominal", "potential_dynamic", "cbf"}  # the point-obstacle field needs obstacles
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Output folder and finished process of ``cdmp reproduce --quick``, run from an empty folder:
    the experiments come with the package."""
    out, elsewhere = tmp_path_factory.mktemp("reproduce"), tmp_path_factory.mktemp("elsewhere")
    proc = subprocess.run(
        [sys.executable, "-m", "cdmp.cli", "reproduce", "--quick", "--out", str(out)],
        cwd=elsewhere,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc


@pytest.fixture(scope="module")
def rows(run):
    return json.loads((run[0] / "summary.json").read_text())


@pytest.fixture(scope="module")
def robot_rows(run):
    if robots_missing():
        pytest.skip(f"the robot experiments need {robots_missing()}")
    return json.loads((run[0] / "robots.json").read_text())


def row(rows, experiment, **match):
    found = [r for r in rows if r["experiment"] == experiment and all(r[k] == v for k, v in match.items())]
    assert len(found) == 1, (experiment, match, [r["method"] for r in found])
    return found[0]


# ---------------------------------------------------------------------------------- the run
def test_quick_run_prints_one_progress_line_per_step_up_to_the_last(run):
    steps = re.findall(r"\[\s*(\d+)/(\d+)\]", run[1].stderr)
    assert steps, run[1].stderr
    counts = [int(k) for k, _ in steps]
    assert counts == list(range(1, len(counts) + 1))
    assert {int(n) for _, n in steps} == {len(counts)}


def test_every_experiment_has_a_valid_png_figure(run):
    pngs = sorted(run[0].glob("*.png"))
    for name in FIGURES:
        assert any(name in p.name for p in pngs), f"no figure named after {name}: {pngs}"
    for p in pngs:
        with Image.open(p) as im:
            im.verify()
        with Image.open(p) as im:
            assert im.format == "PNG" and min(im.size) > 300


def test_summary_rows_have_every_key_and_json_types(rows):
    assert rows
    for r in rows:
        assert KEYS <= set(r), KEYS - set(r)
        assert r["certified"] in (True, False, None)
        assert isinstance(r["safe"], bool) and isinstance(r["reached_goal"], bool)
        assert math.isfinite(r["min_h"]) and r["deviation"] >= 0
        assert r["solve_s"] is None or r["solve_s"] > 0


def test_every_experiment_compares_the_cdmp_with_the_plain_dmp_and_the_baselines(rows):
    for name in {r["experiment"] for r in rows}:
        roles = {r["role"] for r in rows if r["experiment"] == name}
        assert BASELINES | {"cdmp"} <= roles, name
    assert row(rows, "apf", role="potential_points")  # point obstacles wherever there are obstacles


def test_baselines_are_judged_on_their_sampled_motion_and_never_certified(rows):
    for r in rows:
        if r["role"] in BASELINES | {"potential_points"}:
            assert r["certified"] is None
            assert r["safe"] == (r["min_h"] >= 0)
            assert r["lower_bound"] is None


def test_cdmp_safety_is_the_certificates_lower_bound(rows):
    for r in rows:
        if r["role"] in ("cdmp", "collocation"):
            assert r["safe"] == (r["lower_bound"] >= 0)
            assert r["lower_bound"] <= r["min_h"]
            if r["certified"]:
                assert r["safe"] and r["reached_goal"]


def test_the_exact_cdmp_is_certified_on_every_experiment(rows):
    for name in {r["experiment"] for r in rows}:
        r = row(rows, name, role="cdmp", max_deviation=None)
        assert r["certified"], (name, r["note"])


def test_the_plain_dmp_collides_where_the_paper_puts_an_obstacle_on_the_way(rows):
    for name in ("cone", "apf", "runtime", "fidelity", "chess", "draw_rectangle", "draw_triangle", "stack"):
        assert not row(rows, name, role="nominal")["safe"], name


def test_collocation_with_10_points_steps_into_the_ball_between_its_nodes_and_is_not_certified(rows):
    coarse = row(rows, "fidelity", role="collocation", n_points=10)
    assert coarse["certified"] is False
    assert coarse["min_h"] < 0 <= coarse["min_h_at_nodes"]
    assert row(rows, "fidelity", role="collocation", n_points=50)["certified"]


def test_quick_runtime_solves_the_wall_with_10_25_and_50_collocation_points(rows):
    coll = [r for r in rows if r["experiment"] == "runtime" and r["role"] == "collocation"]
    assert sorted(r["n_points"] for r in coll) == [10, 25, 50]
    assert all(r["certified"] for r in coll if r["n_points"] >= 25)


def test_an_infeasible_deviation_bound_is_not_certified_and_says_why(rows):
    bounded = row(rows, "draw_rectangle", role="cdmp", max_deviation=0.015)
    assert bounded["certified"] is False
    assert bounded["deviation_from_nominal"] > 0.015
    assert "max_deviation" in bounded["note"]


def test_drawings_measure_the_shape_by_the_frechet_distance_to_the_demonstration(rows):
    for r in rows:
        expected = (
            "frechet_to_demonstration" if r["experiment"].startswith("draw") else "deviation_from_nominal"
        )
        assert r["deviation"] == r[expected]


def test_cbf_time_is_steps_times_the_time_per_step(rows):
    for r in rows:
        if r["role"] == "cbf":
            assert r["time_per_step_s"] > 0
            steps = r["solve_s"] / r["time_per_step_s"]
            assert steps == pytest.approx(round(steps)) and round(steps) > 100


# ---------------------------------------------------------------------------------- the report
def test_report_states_the_measured_numbers_not_a_canned_claim(run, rows):
    text = (run[0] / "report.html").read_text()
    coarse = row(rows, "fidelity", role="collocation", n_points=10)
    assert f"min h = {coarse['min_h']:.3g} m" in text
    for r in rows:
        assert r["method"].replace("&", "&amp;") in text
    verdicts = re.findall(r"<b>(?:NOT )?reproduced</b>", text)
    assert len(verdicts) >= len({r["experiment"] for r in rows})


def test_report_is_one_self_contained_page_with_every_figure(run):
    text = (run[0] / "report.html").read_text()
    sources = re.findall(r"<img[^>]*src='([^']*)'", text)
    assert len(sources) == len(list(run[0].glob("*.png")))
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert not re.search(r"(src|href)=['\"](?!data:)", text)


def test_report_renders_every_image_in_headless_chromium(run, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("/usr/bin/chromium")
    if chromium is None:
        pytest.skip("chromium is not installed (apt-get install chromium); the report is not rendered")
    page = (run[0] / "report.html").read_text()
    probe = (
        "<script>addEventListener('load', () => { const all = [...document.images]; document.title ="
        " 'loaded ' + all.filter(i => i.complete && i.naturalWidth > 0).length + ' of ' + all.length; });"
        "</script>"
    )
    copy = tmp_path / "report.html"
    copy.write_text(page.replace("</body>", probe + "</body>"))
    proc = subprocess.run(
        [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=10000",
            "--dump-dom",
            copy.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    found = re.search(r"<title>loaded (\d+) of (\d+)</title>", proc.stdout)
    assert found, proc.stderr[-2000:]
    loaded, total = map(int, found.groups())
    assert total == len(list(run[0].glob("*.png"))) and loaded == total


def test_a_non_editable_install_carries_the_experiments(tmp_path):
    # installed into a folder of its own (never into the shared site-packages), then asked from
    # a third folder where the experiments it finds can only be the installed copy
    source, target, elsewhere = tmp_path / "source", tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    # built from a copy, so that the build leaves nothing in the repository
    shutil.copytree(REPO / "src", source / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, source / name)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--target",
            str(target),
            str(source),
        ],
        check=True,
        capture_output=True,
        timeout=600,
    )
    probe = (
        "import cdmp, cdmp.reproduce as r; print(cdmp.__file__); print(r.experiments_folder()); "
        "print(len(list(r.experiments_folder().glob('*.csv'))))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=elsewhere,
        capture_output=True,
        text=True,
        env={"PATH": os.environ.get("PATH", ""), "PYTHONPATH": str(target)},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    package, folder, demos = proc.stdout.split()
    assert Path(package).is_relative_to(target) and Path(folder).is_relative_to(target)
    assert int(demos) == len(list((REPO / "src" / "cdmp" / "experiments").glob("*.csv"))) > 0


def test_a_folder_without_the_experiments_is_refused_naming_it(tmp_path):
    with pytest.raises(ScenarioError, match=re.escape(str(tmp_path))):
        experiments_folder(tmp_path)


# ---------------------------------------------------------------------------------- robot arms
ROBOT_KEYS = {
    "min_distance",
    "closest",
    "joint_limit_violation",
    "goal_error",
    "frechet_to_demonstration",
    "clear",
    "check_s",
}


def test_quick_run_plans_the_block_stacking_and_replays_each_method_on_the_real_meshes(robot_rows):
    assert {r["experiment"] for r in robot_rows} == {"panda_block_stacking"}
    by_role = {r["role"]: r for r in robot_rows}
    assert set(by_role) == {"nominal", "cbf", "cdmp"} and len(robot_rows) == 3
    for r in robot_rows:
        assert ROBOT_KEYS <= set(r), ROBOT_KEYS - set(r)
        assert r["clear"] == (r["min_distance"] >= 0 and r["joint_limit_violation"] == 0)
        assert r["deviation"] == r["frechet_to_demonstration"] > 0 and r["check_s"] > 0
    plain, cdmp = by_role["nominal"], by_role["cdmp"]
    assert plain["min_distance"] < 0 and "finger" in plain["closest"] and not plain["safe"]
    assert cdmp["certified"] and cdmp["clear"] and cdmp["executed_min_distance"] >= 0
    assert cdmp["lower_bound"] <= cdmp["min_h"] and cdmp["tracking_error_max"] < 1e-2


def test_the_robot_experiments_are_kept_out_of_the_paper_experiments_summary(rows, robot_rows):
    assert not {r["experiment"] for r in rows} & set(ROBOT_SCENARIOS)


def test_report_has_the_robot_table_with_the_mujoco_numbers_and_the_film_strip(run, robot_rows):
    text = (run[0] / "report.html").read_text()
    assert "MuJoCo min distance (m)" in text and "panda_block_stacking film strip" in text
    for r in robot_rows:
        assert f"<td>{r['min_distance']:.3g}</td>" in text
        assert f"closest {r['min_distance']:.3g} m" in text
    assert (run[0] / "panda_block_stacking_strip.png").is_file()


def test_without_the_robots_extra_the_report_says_in_one_line_what_to_install(monkeypatch):
    monkeypatch.setattr("cdmp.reproduce.robots_missing", lambda: ["mujoco"])
    points, robots, skipped = selected()
    assert points == list(SCENARIOS) and robots == []
    assert "mujoco" in skipped and "pip install 'cdmp[robots]'" in skipped and "\n" not in skipped
    assert html_text(robot_sections((), {}, {}, skipped)).count(skipped) == 1


def html_text(page):
    return re.sub(r"<[^>]+>", "", page).replace("&#x27;", "'")


def test_only_selects_experiments_and_an_unknown_name_is_refused_before_anything_is_written(tmp_path):
    assert selected(["chess", "gen3_wall_hop"])[:2] == (["chess"], ["gen3_wall_hop"])
    out = tmp_path / "out"
    with pytest.raises(ScenarioError, match="--only.*'castle' is not an experiment"):
        main(out, only=["chess", "castle"])
    assert not out.exists()


def test_cli_only_with_an_unknown_experiment_exits_2_with_one_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "cdmp.cli", "reproduce", "--only", "castle", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "castle" in proc.stderr and not (tmp_path / "o").exists()


def test_a_film_strip_falls_back_to_the_sphere_model_where_mujoco_cannot_render(tmp_path, monkeypatch):
    if robots_missing():
        pytest.skip(f"the robot experiments need {robots_missing()}")
    from cdmp.reproduce._figures import film_strips
    from cdmp.reproduce._runs import Motion, load_scene, run_plain

    def no_gl(*args, **kwargs):
        raise RuntimeError("no libEGL here")

    monkeypatch.setattr("cdmp.robots.render.film_strip", no_gl)
    scene = load_scene("panda_block_stacking", experiments_folder() / ROBOT_SCENARIOS["panda_block_stacking"])
    plain = run_plain(scene)
    shown = [plain, Motion(plain.trace, {**plain.row, "role": "cdmp"})]
    reason = film_strips(scene, shown, tmp_path / "strip.png")
    assert reason == "RuntimeError: no libEGL here"
    with Image.open(tmp_path / "strip.png") as im:
        assert im.format == "PNG" and min(im.size) > 300


# ---------------------------------------------------------------------------------- the shape metric
def brute_force_frechet(P, Q):
    """The recursive definition of Eiter and Mannila (1994), memoised."""

    @cache
    def c(i, j):
        d = float(np.linalg.norm(P[i] - Q[j]))
        if i == 0 and j == 0:
            return d
        if i == 0:
            return max(c(0, j - 1), d)
        if j == 0:
            return max(c(i - 1, 0), d)
        return max(min(c(i - 1, j), c(i - 1, j - 1), c(i, j - 1)), d)

    return c(len(P) - 1, len(Q) - 1)


def test_discrete_frechet_follows_its_recursive_definition():
    rng = np.random.default_rng(7)
    for n, m in itertools.product((1, 2, 5, 9), (1, 3, 8)):
        P, Q = rng.normal(size=(n, 2)), rng.normal(size=(m, 2))
        assert discrete_frechet(P, Q) == pytest.approx(brute_force_frechet(P, Q), abs=1e-12)


def test_discrete_frechet_is_zero_for_equal_curves_and_the_offset_for_a_translated_one():
    s = np.linspace(0, 1, 50)
    P = np.column_stack([s, np.sin(3 * s), s**2])
    assert discrete_frechet(P, P) == 0.0
    offset = np.array([0.01, -0.02, 0.005])
    assert discrete_frechet(P, P + offset) == pytest.approx(np.linalg.norm(offset))


def test_discrete_frechet_sees_a_detour_that_the_end_points_hide():
    s = np.linspace(0, 1, 101)[:, None]
    line = s * [1.0, 0.0]
    bump = line + np.sin(np.pi * s) * [0.0, 0.05]
    assert discrete_frechet(line, bump) == pytest.approx(0.05, abs=1e-3)
    assert discrete_frechet(line, bump) == pytest.approx(discrete_frechet(bump, line))
