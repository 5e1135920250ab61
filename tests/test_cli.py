"""The ``cdmp`` command: exit 0 and a complete JSON result when certified, exit 1 (result still
written) when not, exit 2 with one line on stderr and nothing written on invalid input."""

import json
import os
import stat
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import min_jerk_demo

from cdmp.cli import main

SOLVABLE = {
    "demonstration": {"file": "demo.csv"},
    "safe_set": {"avoid": [{"type": "sphere", "center": [0.5, 0.1], "radius": 0.05}]},
}
# a wall across the whole workspace: no motion from start to goal can stay in the safe set
UNSOLVABLE = {
    "demonstration": {"file": "demo.csv"},
    "safe_set": {
        "avoid": [{"type": "box", "center": [0.5, 0.0], "half_extents": [0.02, 2.0]}],
        "stay_inside": [{"type": "box", "center": [0.5, 0.0], "half_extents": [1.0, 1.0]}],
    },
}

REQUIRED = {
    "status": None,
    "certified": None,
    "message": None,
    "zeta": None,
    "dmp": {
        "alpha_z",
        "beta_z",
        "alpha_s",
        "tau",
        "y0",
        "goal",
        "centers",
        "widths",
        "weights",
        "weights_nominal",
    },
    "trajectory": {"t", "y", "yd"},
    "certificate": {"min_h", "t_end", "n_samples", "between_samples"},
    "timing": {"build_s", "solve_s", "certify_s", "total_s"},
    "solver": {"method", "n_points", "iterations", "status"},
}


def strict_json(text):
    """Parse JSON as the standard defines it (no NaN / Infinity)."""

    def refuse(constant):
        raise ValueError(f"{constant} is not JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture
def folder(tmp_path):
    """demo.csv (2-D minimum-jerk motion from (0, 0) to (1, 0) lifted by 0.1, 1 s) and the
    scenarios solvable.yaml, unsolvable.yaml, invalid.yaml (a negative radius) and via.yaml
    (solvable, with a via point)."""
    T, Y = min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=1.0, n=101, lift=0.1)
    np.savetxt(tmp_path / "demo.csv", np.column_stack([T, Y]), delimiter=",", header="t,x,y", comments="")
    invalid = yaml.safe_load(yaml.safe_dump(SOLVABLE))
    invalid["safe_set"]["avoid"][0]["radius"] = -0.05
    via = dict(SOLVABLE, via_points=[{"t": 0.5, "point": [0.5, 0.2], "tolerance": 0.05}])
    for name, data in [
        ("solvable", SOLVABLE),
        ("unsolvable", UNSOLVABLE),
        ("invalid", invalid),
        ("via", via),
    ]:
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(data))
    return tmp_path


METHODS = {"exact": [], "collocation": ["--method", "collocation", "--points", "30"]}


@pytest.mark.parametrize("options", METHODS.values(), ids=METHODS.keys())
def test_certified_solve_exits_0_and_writes_the_complete_result(folder, capsys, options):
    out = folder / "result.json"
    assert main(["solve", str(folder / "solvable.yaml"), "--out", str(out), *options]) == 0
    result = strict_json(out.read_text())
    for key, inner in REQUIRED.items():
        assert key in result
        assert inner is None or inner <= set(result[key]), f"{key} lacks {inner - set(result[key])}"
    assert result["status"] == "certified" and result["certified"] is True
    assert result["solver"]["method"] == (options[1] if options else "exact")
    n_basis, d = np.shape(result["dmp"]["weights"])
    assert np.shape(result["zeta"]) == (n_basis, d) == (20, 2)
    assert np.shape(result["trajectory"]["y"]) == (len(result["trajectory"]["t"]), 2)
    summary = capsys.readouterr().out.strip().splitlines()
    assert len(summary) == 1 and summary[0].startswith("certified: min h = ") and " s, " in summary[0]
    assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []


def test_a_demonstration_safe_as_it_is_is_reported_as_needing_no_perturbation(folder, capsys):
    # the lifted reach passes 0.5 mm below a ball, inside the NLP's tightening
    lifted = {"type": "sphere", "center": [0.5, 0.2505], "radius": 0.15}
    (folder / "close.yaml").write_text(yaml.safe_dump(dict(SOLVABLE, safe_set={"avoid": [lifted]})))
    out = folder / "result.json"
    assert main(["solve", str(folder / "close.yaml"), "--out", str(out)]) == 0
    assert not np.any(strict_json(out.read_text())["zeta"])
    summary = capsys.readouterr().out.strip()
    assert summary.endswith(
        f"exact with the nominal motion as demonstrated (no perturbation needed) -> {out}"
    )


@pytest.mark.parametrize("options", METHODS.values(), ids=METHODS.keys())
def test_uncertified_solve_exits_1_and_still_writes_status_and_message(folder, capsys, options):
    out = folder / "result.json"
    assert main(["solve", str(folder / "unsolvable.yaml"), "--out", str(out), *options]) == 1
    result = strict_json(out.read_text())
    assert result["status"] in ("unsafe", "infeasible", "solver_failed")
    assert result["certified"] is False and result["message"]
    assert result["certificate"]["min_h"] < 0
    captured = capsys.readouterr()
    assert captured.out.startswith(result["status"]) and "not certified" in captured.err


def test_time_limit_option_stops_an_unsolvable_solve_with_solver_failed(folder, capsys):
    # a speed limit of 0.2 m/s on a 1 m reach of 1 s: nothing certifies, and trying every start
    # takes several seconds
    slow = dict(SOLVABLE, limits={"max_speed": 0.2})
    (folder / "slow.yaml").write_text(yaml.safe_dump(slow))
    out = folder / "result.json"
    assert main(["solve", str(folder / "slow.yaml"), "--out", str(out), "--time-limit", "0.5"]) == 1
    result = strict_json(out.read_text())
    assert result["status"] == "solver_failed" and "time limit of 0.5 s reached" in result["message"]
    assert result["timing"]["total_s"] <= 1.2 * 0.5 + 0.05


BAD_INPUT = {
    "invalid scenario": (["solve", "{f}/invalid.yaml"], "invalid.yaml: safe_set.avoid[0].radius must be > 0"),
    "missing scenario": (["solve", "{f}/absent.yaml"], "absent.yaml: file not found"),
    "unknown method": (["solve", "{f}/solvable.yaml", "--method", "magic"], "invalid choice: 'magic'"),
    "one point": (["solve", "{f}/solvable.yaml", "--points", "1"], "must be between 2 and 20000"),
    "fractional points": (["solve", "{f}/solvable.yaml", "--points", "2.5"], "must be an integer"),
    "no time": (["solve", "{f}/solvable.yaml", "--time-limit", "0"], "--time-limit: must be > 0 seconds"),
    "method that refuses the scenario": (
        ["solve", "{f}/via.yaml", "--method", "collocation"],
        "via.yaml: solver.method collocation cannot solve this scenario",
    ),
    "more collocation points than memory allows": (
        ["solve", "{f}/solvable.yaml", "--method", "collocation", "--points", "5000"],
        "solver.method collocation cannot solve this scenario: n_points must be an integer from 2 to 2000",
    ),
    "unwritable output": (
        ["solve", "{f}/solvable.yaml", "--out", "{f}/demo.csv/result.json"],
        "cannot be written",
    ),
}


@pytest.mark.parametrize("argv, expected", BAD_INPUT.values(), ids=BAD_INPUT.keys())
def test_invalid_input_exits_2_with_a_short_message_and_writes_nothing(folder, capsys, argv, expected):
    argv = [a.format(f=folder) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(folder / "result.json")]
    before = sorted(p.name for p in folder.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err
    assert len(err.strip().splitlines()) <= 2
    assert sorted(p.name for p in folder.iterdir()) == before


def test_invalid_input_leaves_an_existing_result_untouched(folder, capsys):
    out = folder / "result.json"
    out.write_text("previous result")
    assert main(["solve", str(folder / "invalid.yaml"), "--out", str(out)]) == 2
    assert out.read_text() == "previous result"


def test_invalid_input_from_the_command_line_prints_no_traceback(folder):
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "cdmp.cli",
            "solve",
            str(folder / "invalid.yaml"),
            "--out",
            str(folder / "result.json"),
        ],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2
    assert run.stderr.startswith("cdmp: error: ") and len(run.stderr.strip().splitlines()) == 1
    assert not (folder / "result.json").exists()


def test_demo_writes_a_figure_and_a_certified_result(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    assert (out / "wall_hop.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert strict_json((out / "wall_hop.json").read_text())["certified"] is True
    assert "certified: min h = " in capsys.readouterr().out


def test_reproduce_is_a_command(capsys):
    assert main(["reproduce", "--help"]) == 0
    assert "--quick" in capsys.readouterr().out


def test_reproduce_without_the_baselines_extra_asks_for_it_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "movement_primitives", None)  # as if not installed
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "pip install 'cdmp[baselines]'" in err and "movement_primitives" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_demo_needs_no_package_of_the_baselines_extra(tmp_path):
    # a new process in which the extra's packages cannot be imported, as in a core install
    code = (
        "import sys; sys.modules.update(movement_primitives=None, pytransform3d=None); "
        "from cdmp.cli import main; sys.exit(main(['demo', '--out', sys.argv[1]]))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "demo")], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert (tmp_path / "demo" / "wall_hop.json").is_file()


HEAVY = ("casadi", "pydantic", "yaml", "scipy", "matplotlib", "threadpoolctl")
"""Packages that ``import cdmp`` and ``cdmp --help`` must not load: they are for solving."""


@pytest.mark.parametrize(
    "code",
    ["import cdmp", "import cdmp, cdmp.cli; cdmp.cli.main(['--help'])"],
    ids=["import cdmp", "cdmp --help"],
)
def test_import_and_help_load_no_solver_package(code):
    # a new process: this one has imported them all already
    check = f"{code}\nimport sys; print(sorted(set({HEAVY!r}) & set(sys.modules)))"
    run = subprocess.run(
        [sys.executable, "-c", check],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)),
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip().splitlines()[-1] == "[]"


def test_the_package_s_public_names_load_on_first_use():
    import cdmp

    assert set(cdmp.__all__) <= set(dir(cdmp))
    assert all(getattr(cdmp, name) is not None for name in cdmp.__all__)
    assert cdmp.Planner.__name__ == "Planner" and isinstance(cdmp.__version__, str)
    with pytest.raises(AttributeError, match="no attribute 'Nonexistent'"):
        cdmp.Nonexistent  # noqa: B018


# ------------------------------------------------------------------------------ --out
def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and len(captured.err.strip().splitlines()) <= 2
    return code, captured.err


def must_not_solve(*args, **kwargs):
    raise AssertionError("the scenario was solved although --out is refused")


@pytest.mark.parametrize(
    "out",
    ["", ".", "/", "{f}", "{f}/sub/", "{f}/demo.csv/result.json", "{f}/r\0.json"],
    ids=["empty", "dot", "root", "folder", "trailing slash", "below a file", "NUL"],
)
def test_out_that_cannot_be_the_result_file_is_refused_before_solving(folder, capsys, monkeypatch, out):
    monkeypatch.setattr("cdmp.scenario.Scenario.solve", must_not_solve)
    before = sorted(p.name for p in folder.iterdir())
    code, err = run(["solve", str(folder / "solvable.yaml"), "--out", out.format(f=folder)], capsys)
    assert code == 2 and err.startswith("cdmp: error: ")
    assert sorted(p.name for p in folder.iterdir()) == before


@pytest.mark.parametrize("name", ["solvable.yaml", "demo.csv", "link to demo.csv", "hard link to demo.csv"])
def test_out_that_is_an_input_is_refused_and_the_input_kept(folder, capsys, monkeypatch, name):
    monkeypatch.setattr("cdmp.scenario.Scenario.solve", must_not_solve)
    if name.startswith("link"):
        (folder / name).symlink_to(folder / "demo.csv")
    elif name.startswith("hard link"):
        os.link(folder / "demo.csv", folder / name)
    inputs = {p: p.read_bytes() for p in (folder / "solvable.yaml", folder / "demo.csv")}
    code, err = run(["solve", str(folder / "solvable.yaml"), "--out", str(folder / name)], capsys)
    assert code == 2 and "is an input of the scenario" in err
    assert {p: p.read_bytes() for p in inputs} == inputs


def test_out_that_is_a_pipe_or_device_is_refused_and_kept(folder, capsys):
    os.mkfifo(folder / "pipe")
    targets = [folder / "pipe"]
    try:
        os.mknod(folder / "null", 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # a copy of /dev/null
        targets.append(folder / "null")
    except PermissionError:
        pass  # only root may create a device
    for target in targets:
        kind = stat.S_IFMT(target.stat().st_mode)
        code, err = run(["solve", str(folder / "solvable.yaml"), "--out", str(target)], capsys)
        assert code == 2 and "is not a regular file" in err
        assert stat.S_IFMT(target.stat().st_mode) == kind


def test_symlink_at_out_is_followed_and_stays_a_link(folder, capsys):
    (folder / "results").mkdir()
    (folder / "results" / "r.json").write_text("previous result")
    (folder / "latest.json").symlink_to(folder / "results" / "r.json")
    code, _ = run(["solve", str(folder / "solvable.yaml"), "--out", str(folder / "latest.json")], capsys)
    assert code == 0 and (folder / "latest.json").is_symlink()
    assert strict_json((folder / "results" / "r.json").read_text())["certified"] is True


# ------------------------------------------------------------------------------ bugs, usage, version
def crash(*args, **kwargs):
    raise RuntimeError("an unexpected failure\nover two lines")


def test_internal_error_exits_3_in_two_lines_and_removes_the_previous_result(folder, capsys, monkeypatch):
    monkeypatch.setattr("cdmp.scenario.Scenario.solve", crash)
    out = folder / "result.json"
    out.write_text("previous result")
    code, err = run(["solve", str(folder / "solvable.yaml"), "--out", str(out)], capsys)
    assert code == 3 and not out.exists()
    first, second = err.strip().splitlines()
    assert "bug in cdmp" in first and "RuntimeError: an unexpected failure over two lines" in first
    assert "--debug" in second


def test_a_value_error_inside_a_solver_is_a_bug_not_an_input_error(folder, capsys, monkeypatch):
    """Only a solver's refusal of the problem (a FieldError naming the option) is the user's; any
    other ValueError from inside it exits 3, so that a bug is not reported as bad input."""

    def broken(*args, **kwargs):
        raise ValueError("operands could not be broadcast together")

    monkeypatch.setattr("cdmp.scenario.solve", broken)
    code, err = run(["solve", str(folder / "solvable.yaml"), "--out", str(folder / "r.json")], capsys)
    assert code == 3 and "bug in cdmp" in err and not (folder / "r.json").exists()


def test_debug_flag_shows_the_traceback_of_an_internal_error(folder, capsys, monkeypatch):
    monkeypatch.setattr("cdmp.scenario.Scenario.solve", crash)
    assert main(["solve", str(folder / "solvable.yaml"), "--out", str(folder / "r.json"), "--debug"]) == 3
    assert "Traceback" in capsys.readouterr().err


def test_usage_error_is_one_line(capsys):
    assert main(["solve", "x.yaml"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--out" in err and "--help" in err


def test_version_is_the_package_version(capsys):
    from importlib.metadata import version

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"cdmp {version('cdmp')}"


def test_long_reason_is_cut_on_stderr_but_whole_in_the_result(folder, capsys, monkeypatch):
    from cdmp.scenario import Scenario

    solve = Scenario.solve

    def many_reasons(self, *args):
        result = solve(self, *args)
        result.message = "; ".join(f"via_points[{i}] is missed by 0.2" for i in range(1000))
        return result

    monkeypatch.setattr(Scenario, "solve", many_reasons)
    out = folder / "result.json"
    code, err = run(["solve", str(folder / "unsolvable.yaml"), "--out", str(out)], capsys)
    assert code == 1 and len(err) < 500
    assert "via_points[999]" in strict_json(out.read_text())["message"]


def test_result_that_cannot_be_serialised_is_an_internal_error_that_removes_the_previous_one(
    folder, capsys, monkeypatch
):
    monkeypatch.setattr("cdmp.result.Result.to_json", crash)
    out = folder / "result.json"
    out.write_text("previous result")
    code, _ = run(["solve", str(folder / "solvable.yaml"), "--out", str(out)], capsys)
    assert code == 3 and not out.exists()
    assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []


def test_interrupted_solve_writes_nothing_and_says_so(folder, capsys, monkeypatch):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("cdmp.scenario.Scenario.solve", interrupt)
    out = folder / "result.json"
    out.write_text("previous result")
    code, err = run(["solve", str(folder / "solvable.yaml"), "--out", str(out)], capsys)
    assert code == 130 and "interrupted" in err and out.read_text() == "previous result"
