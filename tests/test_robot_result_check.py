"""A robot scenario's result carries the independent MuJoCo check on the real meshes, which
withdraws a certificate it contradicts, and ``cdmp solve --export-csv`` writes the motion for a
joint controller (robot scenarios only, a certified motion unless asked, never a partial file).
The real Gen3 is planned twice (a few seconds each); the CLI's rules use the toy arm."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_scenario_robot import GEN3_REACH, SWEEP, gen3_reach, toy_models, write  # noqa: F401 -- a fixture

import cdmp
from cdmp.cli import main
from cdmp.scenario import load_scenario


def read_csv(path):
    header = path.read_text().splitlines()[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_a_certified_gen3_reach_carries_a_clear_mujoco_check_and_exports_1khz_joint_commands(
    tmp_path, capsys
):
    pytest.importorskip("mujoco")
    path = gen3_reach(tmp_path)
    assert (
        main(["solve", str(path), "--out", str(tmp_path / "r.json"), "--export-csv", str(tmp_path / "q.csv")])
        == 0
    )
    out = json.loads((tmp_path / "r.json").read_text())
    check = out["mujoco_check"]
    assert out["certified"] and check["ran"] and check["ok"] and check["unchecked"] == []
    assert check["min_distance"] > 0 and check["joint_limit_violation"] == 0 and check["rate_hz"] >= 999
    assert check["executed"]["min_distance"] > 0 and check["executed"]["tracking_error_max"] < 1e-3
    assert check["where"]["geoms"][1] == "obstacle0"  # the closest pair is the arm and the box
    header, rows = read_csv(tmp_path / "q.csv")
    assert header == ["t"] + [f"q{j}" for j in range(1, 8)] + [f"qd{j}" for j in range(1, 8)]
    t, q, qd = rows[:, 0], rows[:, 1:8], rows[:, 8:]
    np.testing.assert_allclose(np.diff(t), 1e-3, atol=1e-9)
    assert t[0] == 0 and t[-1] >= out["trajectory"]["t"][-1]
    start = load_scenario(path).problem.dmp.y0
    np.testing.assert_allclose(q[0], start, atol=1e-9)
    np.testing.assert_allclose(qd[0], 0, atol=1e-9)
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=2e-3)  # qd is q's rate
    assert "controller samples:" in capsys.readouterr().out


def test_a_cover_that_lies_is_caught_on_the_real_meshes_and_the_certificate_withdrawn(tmp_path, monkeypatch):
    # a cover of 1 mm balls at the old centres no longer contains the meshes: the plan it certifies
    # (the nominal swing, its centres 1.3 cm from the box) runs the real forearm 6 mm into the box
    pytest.importorskip("mujoco")
    import cdmp.robots

    real = cdmp.robots.load_robot

    def shrunk(model, tool=None):
        arm = real(model, tool=tool)
        arm.radii = np.full_like(arm.radii, 1e-3)
        return arm

    monkeypatch.setattr(cdmp.robots, "load_robot", shrunk)
    box = {"type": "box", "center": [0.5, 0.0, 0.45], "half_extents": [0.045, 0.045, 0.045]}
    path = gen3_reach(tmp_path, {**GEN3_REACH, "safe_set": {**GEN3_REACH["safe_set"], "avoid": [box]}})
    assert (
        main(["solve", str(path), "--out", str(tmp_path / "r.json"), "--export-csv", str(tmp_path / "q.csv")])
        == 1
    )
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["status"] == "unsafe" and not out["certified"] and not out["certificate"]["certified"]
    assert out["mujoco_check"]["min_distance"] < 0 and not out["mujoco_check"]["ok"]
    assert out["message"].startswith("the certificate is withdrawn: the MuJoCo check contradicts it")
    assert "withdrawn by the MuJoCo check" in out["certificate"]["reason"]
    assert not (tmp_path / "q.csv").exists()  # an uncertified motion is not exported


@pytest.mark.usefixtures("toy_models")
def test_the_toy_arm_exports_its_certified_motion_with_one_column_per_joint(tmp_path):
    path = write(tmp_path, SWEEP)
    assert (
        main(["solve", str(path), "--out", str(tmp_path / "r.json"), "--export-csv", str(tmp_path / "q.csv")])
        == 0
    )
    header, rows = read_csv(tmp_path / "q.csv")
    assert header == ["t", "q1", "q2", "q3", "qd1", "qd2", "qd3"] and rows.shape[1] == 7
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["mujoco_check"] == {"ran": False, "reason": "the robot has no model file for MuJoCo to load"}


@pytest.mark.usefixtures("toy_models")
def test_an_uncertified_motion_is_exported_only_when_asked_and_an_old_export_is_removed(tmp_path, capsys):
    path, csv = write(tmp_path, SWEEP), tmp_path / "q.csv"
    csv.write_text("an old export\n")
    args = [
        "solve",
        str(path),
        "--out",
        str(tmp_path / "r.json"),
        "--export-csv",
        str(csv),
        "--time-limit",
        "1e-6",
    ]
    assert main(args) == 1
    assert not csv.exists()
    assert "--export-csv " + str(csv) + " not written: the motion is not certified" in capsys.readouterr().err
    assert main([*args, "--export-uncertified"]) == 1
    header, rows = read_csv(csv)
    assert header[0] == "t" and len(rows) > 1000


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--export-uncertified"], "cdmp: error: --export-uncertified: needs --export-csv FILE"),
        (["--export-csv", "{out}"], "cdmp: error: --export-csv: names the same file as --out"),
        (["--export-csv", "{scene}"], "is an input of the scenario"),
    ],
)
@pytest.mark.usefixtures("toy_models")
def test_bad_export_arguments_are_refused_in_one_line_writing_nothing(tmp_path, capsys, extra, message):
    path, out = write(tmp_path, SWEEP), tmp_path / "r.json"
    before = path.read_text()
    extra = [a.format(out=out, scene=path) for a in extra]
    assert main(["solve", str(path), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists() and path.read_text() == before


def test_a_scenario_without_a_robot_is_not_exported_as_joint_commands(tmp_path, capsys):
    path = Path(cdmp.__file__).parent / "examples" / "wall_hop.yaml"  # a point in 3-D, no robot
    assert (
        main(["solve", str(path), "--out", str(tmp_path / "r.json"), "--export-csv", str(tmp_path / "q.csv")])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert (
        err.endswith(
            "--export-csv: is for robot scenarios (its columns are joint commands); this scenario "
            "has no robot: block"
        )
        and "\n" not in err
    )
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "q.csv").exists()


def test_a_half_space_to_stay_inside_is_checked_as_the_solid_beyond_it_and_a_cone_is_listed_unchecked():
    pytest.importorskip("mujoco")
    from cdmp.robots import load_robot
    from cdmp.robots.mujoco_check import check_motion, world_obstacles
    from cdmp.safe_set import SafeSet
    from cdmp.shapes import Cone, HalfSpace

    arm = load_robot("panda")
    ready = np.array([[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]] * 2)  # the hand's top near 0.6 m
    cone = Cone([0.5, 0.5, 0.0], [0.0, 0.0, 1.0], 0.2, 0.05, 0.01)
    below = SafeSet(stay_inside=[HalfSpace([0, 0, 1], 1.5)], avoid=[cone])  # a ceiling at 1.5 m
    obstacles, unchecked = world_obstacles(below)
    assert unchecked == ["avoid cone"] and len(obstacles) == 1
    assert check_motion(arm, [0.0, 1.0], ready, obstacles)["min_obstacle_distance"] > 0
    low = world_obstacles(SafeSet(stay_inside=[HalfSpace([0, 0, 1], 0.4)]))[0]  # a ceiling at 0.4 m
    assert check_motion(arm, [0.0, 1.0], ready, low)["min_obstacle_distance"] < 0


def test_a_box_to_stay_inside_is_checked_as_the_six_half_spaces_beyond_its_faces():
    pytest.importorskip("mujoco")
    from cdmp.robots import load_robot
    from cdmp.robots.mujoco_check import check_motion, world_obstacles
    from cdmp.safe_set import SafeSet
    from cdmp.shapes import Box, HalfSpace

    arm = load_robot("panda")
    ready = np.array([[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]] * 2)  # meshes up to z 0.78, x 0.35 m

    def least(region):
        obstacles, unchecked = world_obstacles(SafeSet(stay_inside=[region]))
        assert unchecked == []
        return check_motion(arm, [0.0, 1.0], ready, obstacles)["min_obstacle_distance"]

    # each face alone near the arm: the box's distance is that face's half-space's, on either side
    for axis, side, face in ((2, 1.0, 0.82), (0, 1.0, 0.42), (1, -1.0, -0.17)):
        centre, half = np.zeros(3), np.full(3, 2.0)
        centre[axis], half[axis] = side * (side * face - 1.0), 1.0
        normal = np.zeros(3)
        normal[axis] = side
        box, plane = least(Box(centre, half)), least(HalfSpace(normal, side * face))
        assert 0 < plane < 0.1 and box == pytest.approx(plane, abs=1e-9)
    assert least(Box([0.0, 0.0, 0.0], [2.0, 2.0, 0.4])) < 0  # a ceiling at 0.4 m, through the hand
    rounded = SafeSet(stay_inside=[Box([0.0, 0.0, 0.0], [2.0, 2.0, 2.0], rounding=0.1)])
    assert world_obstacles(rounded) == ([], ["stay inside box"])
