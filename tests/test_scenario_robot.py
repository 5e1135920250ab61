"""Scenario files with a ``robot:`` block: the motion is a joint trajectory of the arm, the
obstacles are in its base frame, and bad robot input is refused with one line naming the field
(exit 2, nothing written). The real models (``cdmp.robots``, an optional extra) are used where the
test is about them (loading, data sheet, continuous joints, the Gen3 planned end to end); the tests
of the scenario's own rules stand a tiny fake arm in for them (the toy arm of tests/toy_robot.py)."""

import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import min_jerk_demo, nominal_min_h, write_joint_scene
from toy_robot import toy_arm

import cdmp
from cdmp.cli import main
from cdmp.joint_safe_set import JointSafeSet
from cdmp.scenario import ScenarioError, load_scenario
from cdmp.shapes import NUMPY

GEN3_HOME = np.array([0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57])
"""Kinova's home pose of the Gen3 (tool forward at 0.43 m height)."""
GEN3_REACH = {
    "robot": {"model": "kinova_gen3", "joint_margin": 0.05},
    "demonstration": {"file": "joints.csv"},
    "safe_set": {
        "avoid": [{"type": "box", "center": [0.5, 0.0, 0.45], "half_extents": [0.03, 0.03, 0.03]}],
        "blend": 0.005,
        "margin": 0.005,
    },
}
"""The Gen3 swings its base from -0.6 to 0.6 rad at home; the nominal wrist passes through the box."""

SWEEP = {
    "robot": {"model": "toy3", "joint_margin": 0.05},
    "demonstration": {"file": "joints.csv"},
    "safe_set": {
        "avoid": [{"type": "sphere", "center": [0.6, 0.0, 0.3], "radius": 0.05}],
        "blend": 0.01,
        "margin": 0.005,
    },
}


@pytest.fixture
def toy_models(monkeypatch):
    """``cdmp.robots`` knowing one model, ``toy3``; its submodules (the IK) are the real ones,
    whether or not a test before imported them."""
    module = types.ModuleType("cdmp.robots")
    module.__path__ = [str(Path(cdmp.__file__).parent / "robots")]

    def load_robot(model, tool=None):
        if model != "toy3":
            raise ValueError(f"unknown robot model {model!r}; the models are toy3")
        return toy_arm()

    module.load_robot = load_robot
    monkeypatch.setitem(sys.modules, "cdmp.robots", module)


def write(tmp_path, scenario, start=(-1.0, -0.3, 0.8), goal=(1.0, -0.3, 0.8), duration=1.0):
    T, Q = min_jerk_demo(np.asarray(start), np.asarray(goal), duration=duration)
    return write_joint_scene(tmp_path, scenario, T, Q)


def refused(tmp_path, scenario, **demo):
    with pytest.raises(ScenarioError) as err:
        load_scenario(write(tmp_path, scenario, **demo))
    return str(err.value)


def test_a_robot_scenario_plans_the_arm_in_joint_space_around_a_base_frame_obstacle(tmp_path, toy_models):
    scenario = load_scenario(write(tmp_path, SWEEP))
    safe = scenario.problem.safe_set
    assert isinstance(safe, JointSafeSet) and scenario.robot.name == "toy3"
    assert safe.world.avoid[0].dim == 3 and safe.margin == 0.005
    np.testing.assert_allclose(safe.joint_margin, 0.05)
    result = scenario.solve()
    assert result.certified, result.message
    assert result.trajectory["y"].shape[1] == 3


def gen3_reach(tmp_path, scenario=GEN3_REACH, start=-0.6, goal=0.6):
    return write(
        tmp_path,
        scenario,
        GEN3_HOME + [start, 0, 0, 0, 0, 0, 0],
        GEN3_HOME + [goal, 0, 0, 0, 0, 0, 0],
        duration=2.0,
    )


def test_the_joint_speed_and_acceleration_limits_default_to_the_robots_data_sheet(tmp_path):
    scenario = load_scenario(gen3_reach(tmp_path))
    arm, limits = scenario.robot, scenario.problem.limits
    assert arm.name == "kinova_gen3" and arm.max_velocity is not None and arm.max_acceleration is not None
    np.testing.assert_array_equal(limits.max_speed, arm.max_velocity)
    np.testing.assert_array_equal(limits.max_acceleration, arm.max_acceleration)
    mine = load_scenario(gen3_reach(tmp_path, {**GEN3_REACH, "limits": {"max_speed": 2.0}})).problem.limits
    np.testing.assert_array_equal(mine.max_speed, [2.0])  # the scenario's own bound wins
    np.testing.assert_array_equal(mine.max_acceleration, arm.max_acceleration)


def test_the_gen3s_continuous_joints_may_turn_past_any_angle_its_limited_ones_may_not(tmp_path):
    # the base joint turns 7 rad (beyond +-2 pi): the model gives it no limits (+-inf)
    scenario = load_scenario(gen3_reach(tmp_path, start=-3.5, goal=3.5))
    safe = scenario.problem.safe_set
    assert np.isinf(scenario.robot.lower[0]) and np.isfinite(safe.lipschitz) and safe.lipschitz > 1
    assert np.isfinite(scenario.problem.delta) and scenario.problem.delta > 0
    text = refused(tmp_path, GEN3_REACH, start=GEN3_HOME + [0, 2.3, 0, 0, 0, 0, 0], goal=GEN3_HOME)
    assert "scene.yaml: start[1] = 2.56 is outside the limits [-2.41, 2.41] of joint Actuator2" in text


def test_an_unknown_robot_model_is_refused_by_the_real_loader(tmp_path):
    text = refused(tmp_path, {**SWEEP, "robot": {"model": "ur5"}})
    assert (
        "scene.yaml: robot.model: robot model must be kinova_gen3, panda or a .urdf / .xml path, got 'ur5'"
        in text
    )
    assert "\n" not in text
    text = refused(tmp_path, {**SWEEP, "robot": {"model": "missing.urdf"}})
    assert "scene.yaml: robot.model: robot model file not found" in text and "missing.urdf" in text


TWO_LINK_URDF = """<robot name="two">
  <link name="base"><collision><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="upper"><collision><origin xyz="0 0 0.2"/><geometry><box size="0.05 0.05 0.4"/></geometry></collision></link>
  <link name="lower"><collision><origin xyz="0 0 0.15"/><geometry><box size="0.04 0.04 0.3"/></geometry></collision></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
</robot>
"""
TWO_LINK_MJCF = """<mujoco model="two">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base"><geom type="box" size="0.05 0.05 0.05" pos="0 0 0.05"/>
      <body name="upper" pos="0 0 0.1"><joint name="shoulder" axis="0 1 0" range="-1.5 1.5"/>
        <geom type="box" size="0.025 0.025 0.2" pos="0 0 0.2"/>
        <body name="lower" pos="0 0 0.4"><joint name="elbow" axis="0 1 0" range="-2 2"/>
          <geom type="box" size="0.02 0.02 0.15" pos="0 0 0.15"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
"""The same two-link arm (a shoulder and an elbow about y) as a URDF and as an MJCF."""
TWO_LINK = {
    "demonstration": {"file": "joints.csv"},
    "safe_set": {"avoid": [{"type": "sphere", "center": [0.6, 0.0, 0.3], "radius": 0.05}]},
}


@pytest.mark.parametrize(
    "field, name, text",
    [("urdf", "two.urdf", TWO_LINK_URDF), ("mjcf", "two.xml", TWO_LINK_MJCF)],
    ids=["urdf", "mjcf"],
)
def test_a_robot_is_read_from_a_urdf_or_mjcf_path_relative_to_the_scenario(tmp_path, field, name, text):
    pytest.importorskip("mujoco")
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / name).write_text(text)
    scenario = {**TWO_LINK, "robot": {field: f"arms/{name}"}}
    loaded = load_scenario(write(tmp_path, scenario, start=(-0.5, 0.3), goal=(0.5, 0.3)))
    arm = loaded.robot
    assert arm.joint_names == ["shoulder", "elbow"] and arm.model_file == str(tmp_path / "arms" / name)
    np.testing.assert_allclose([arm.lower, arm.upper], [[-1.5, -2.0], [1.5, 2.0]])
    assert set(arm.cover_excess) == {"base", "upper", "lower"}  # generated with the cover
    assert all(0 <= e <= 0.05 for e in arm.cover_excess.values())
    assert isinstance(loaded.problem.safe_set, JointSafeSet)


def test_a_scenario_narrows_the_model_files_joint_limits(tmp_path):
    pytest.importorskip("mujoco")
    (tmp_path / "two.urdf").write_text(TWO_LINK_URDF)
    scenario = {**TWO_LINK, "robot": {"urdf": "two.urdf", "lower": [-1.0, -1.8], "upper": [1.2, 2.0]}}
    arm = load_scenario(write(tmp_path, scenario, start=(-0.5, 0.3), goal=(0.5, 0.3))).robot
    np.testing.assert_allclose([arm.lower, arm.upper], [[-1.0, -1.8], [1.2, 2.0]])


@pytest.mark.parametrize(
    "limits, message",
    [
        ({"lower": [-1.0, -2.5]}, "robot.lower[1] = -2.5 (elbow) is outside the model's range [-2, 2]"),
        ({"upper": [1.6, 2.0]}, "robot.upper[0] = 1.6 (shoulder) is outside the model's range [-1.5, 1.5]"),
        ({"upper": [1.0]}, "robot.upper must have 2 values, got 1"),
        ({"lower": [0.6, 0.0], "upper": [0.5, 1.0]}, "robot.lower[0] = 0.6 is not below the upper limit 0.5"),
    ],
)
def test_joint_limits_wider_than_the_model_files_or_empty_exit_2_naming_the_field(
    tmp_path, capsys, limits, message
):
    pytest.importorskip("mujoco")
    (tmp_path / "two.urdf").write_text(TWO_LINK_URDF)
    path = write(
        tmp_path, {**TWO_LINK, "robot": {"urdf": "two.urdf", **limits}}, start=(-0.5, 0.3), goal=(0.5, 0.3)
    )
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and not (tmp_path / "r.json").exists()


def test_the_pandas_own_urdf_loads_by_path_with_its_fingers_fixed(tmp_path):
    pytest.importorskip("mujoco")
    from cdmp.robots import model as models

    urdf = models.BUILTIN["panda"]["file"]()
    scenario = {
        **TWO_LINK,
        "robot": {"urdf": str(urdf), "fixed_joints": ["panda_finger_joint1", "panda_finger_joint2"]},
    }
    ready = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
    goal = (0.3, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
    arm = load_scenario(write(tmp_path, scenario, start=ready, goal=goal)).robot
    assert arm.joint_names == [f"panda_joint{j}" for j in range(1, 8)]
    # its SRDF's disabled pairs, and the built-in's flange, when the scenario names them
    srdf = urdf.parents[1] / "srdf" / "panda.srdf"
    scenario["robot"].update(srdf=str(srdf), flange="panda_hand_tcp")
    from cdmp.robots import load_robot

    named = load_scenario(write(tmp_path, scenario, start=ready, goal=goal)).robot
    builtin = load_robot("panda")
    assert len(arm.self_pairs) > len(named.self_pairs) == len(builtin.self_pairs)
    assert named.flange == builtin.flange == "panda_hand_tcp" != arm.flange


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("flange", "hand", "robot.flange names no link of two.urdf: 'hand' (its links: "),
        ("flange", "", "robot.flange names no link of two.urdf: '' (its links: "),
        ("srdf", "bad.srdf", "robot.srdf is not an SRDF file (XML) that can be read: unclosed token"),
        ("srdf", "missing.srdf", "robot.srdf must be the path of an existing .srdf file, got 'missing.srdf'"),
        ("srdf", "two.urdf", "robot.srdf must be the path of an existing .srdf file, got 'two.urdf'"),
    ],
)
def test_a_flange_that_is_no_link_or_an_srdf_that_is_no_readable_srdf_file_exits_2_naming_the_field(
    tmp_path, capsys, field, value, message
):
    pytest.importorskip("mujoco")
    (tmp_path / "two.urdf").write_text(TWO_LINK_URDF)
    (tmp_path / "bad.srdf").write_text("<robot><disable_collisions link1='a'")
    path = write(
        tmp_path,
        {**TWO_LINK, "robot": {"urdf": "two.urdf", field: value}},
        start=(-0.5, 0.3),
        goal=(0.5, 0.3),
    )
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and not (tmp_path / "r.json").exists()


ONE_ROBOT = "robot needs exactly one of 'model' (kinova_gen3, panda or a path), 'urdf' or 'mjcf' (a path)"


@pytest.mark.parametrize(
    "robot, message",
    [
        ({"model": "toy3", "urdf": "arm.urdf"}, f"{ONE_ROBOT}, got model and urdf"),
        ({"urdf": "arm.urdf", "mjcf": "arm.xml"}, f"{ONE_ROBOT}, got urdf and mjcf"),
        ({"joint_margin": 0.05}, f"{ONE_ROBOT}, got none"),
        ({"urdf": "arm.xml"}, "robot.urdf must be the path of a .urdf file, got 'arm.xml'"),
        ({"mjcf": "arm.urdf"}, "robot.mjcf must be the path of a .xml file, got 'arm.urdf'"),
        ({"urdf": "missing.urdf"}, "robot.urdf: robot model file not found"),
    ],
)
def test_a_robot_named_twice_or_not_at_all_or_by_the_wrong_kind_of_file_exits_2_naming_the_field(
    tmp_path, capsys, robot, message
):
    pytest.importorskip("mujoco")
    path = write(tmp_path, {**SWEEP, "robot": robot})
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert f"scene.yaml: {message}" in err and "\n" not in err and not (tmp_path / "r.json").exists()


def test_the_gen3_reaches_past_a_box_certified_and_clear_of_it_on_its_real_meshes(tmp_path):
    pytest.importorskip("mujoco")
    from cdmp.robots.mujoco_check import check_motion

    path = gen3_reach(tmp_path)
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["certified"] and out["robot"]["model"] == "kinova_gen3"
    assert (
        out["certificate"]["lipschitz"] == pytest.approx(out["robot"]["lipschitz"])
        and out["robot"]["lipschitz"] > 1
    )
    scenario = load_scenario(path)
    assert nominal_min_h(scenario.problem) < 0  # the nominal swing hits the box's cover
    t, q = np.array(out["trajectory"]["t"]), np.array(out["trajectory"]["y"])
    report = check_motion(scenario.robot, t, q, scenario.problem.safe_set.world.avoid)
    assert report["min_distance"] > 0 and report["joint_limit_violation"] == 0


def test_the_cli_result_names_the_robot_its_joints_the_constant_and_the_tool_path(
    tmp_path, toy_models, capsys
):
    assert main(["solve", str(write(tmp_path, SWEEP)), "--out", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    arm = toy_arm()
    assert out["robot"]["model"] == "toy3" and out["robot"]["joint_names"] == arm.joint_names
    assert (
        out["robot"]["lipschitz"] == pytest.approx(out["certificate"]["lipschitz"])
        and out["robot"]["lipschitz"] > 1
    )
    q, tool = np.array(out["trajectory"]["y"]), np.array(out["trajectory"]["tool"])
    assert q.shape[1] == 3 and tool.shape == (len(q), 3)
    np.testing.assert_allclose(tool[-1], arm.tool_point(NUMPY, q[-1:])[0])


@pytest.mark.parametrize(
    "change, demo, message",
    [
        ({"robot": {"model": "ur5"}}, {}, "robot.model: unknown robot model 'ur5'"),  # as a loader says it
        ({"start": [-1.0, -0.3, 3.0]}, {}, "start[2] = 3 is outside the limits [-2.9, 2.9] of joint joint3"),
        (
            {},
            {"start": (-1, -0.3, 0.8, 0), "goal": (1, -0.3, 0.8, 0)},
            "demonstration has 4 joint columns but the robot toy3 has 3 joints (joint1, joint2, joint3)",
        ),
        (
            {"safe_set": {"avoid": [{"type": "sphere", "center": [0.6, 0.0], "radius": 0.05}]}},
            {},
            "safe_set.avoid[0] is a 2-D sphere but the base frame is 3-D",
        ),
        (
            {"robot": {"model": "toy3", "joint_margin": [0.1, 2.5, 0.1]}},
            {},
            "robot.joint_margin leaves no room in the limits of joint 2",
        ),
        (
            {"robot": {"model": "toy3", "tool": [0.0, 0.1]}},
            {},
            "robot.tool must have 3 coordinates (the tool point in the flange frame, m), got 2",
        ),
    ],
)
def test_bad_robot_input_is_refused_naming_the_field(tmp_path, toy_models, change, demo, message):
    text = refused(tmp_path, {**SWEEP, **change}, **demo)
    assert f"scene.yaml: {message}" in text and "\n" not in text


def test_a_start_in_collision_is_refused(tmp_path, toy_models):
    # the forearm starts inside the obstacle
    text = refused(tmp_path, {**SWEEP, "start": [0.0, -0.3, 0.8]})
    assert "start [0.0, -0.3, 0.8] is not in the safe set" in text
    assert "worst term: the world's avoid[0] (sphere) against a sphere of link 3" in text
    assert "the collision cover may be larger than the meshes" in text  # a toy arm reports no excess


PANDA_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def test_a_goal_folding_the_pandas_hand_into_its_first_link_is_refused_naming_both_links(tmp_path):
    pytest.importorskip("mujoco")
    from cdmp.reproduce import EXPERIMENTS

    scenario = yaml.safe_load((EXPERIMENTS / "panda_self_collision.yaml").read_text())
    scenario["demonstration"]["file"] = str(EXPERIMENTS / "panda_self_collision_joints.csv")
    scenario["goal"] = [-0.17, -0.96, -0.24, -2.99, -0.85, 0.84, 0.12]  # inside the joint limits and margin
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(scenario))
    with pytest.raises(ScenarioError) as err:
        load_scenario(tmp_path / "scene.yaml")
    text = str(err.value)
    assert "scene.yaml: goal [-0.17, -0.96, -0.24, -2.99, -0.85, 0.84, 0.12] is not in the safe set" in text
    assert "worst term: self collision of panda_link1 / panda_hand (-41.5 mm" in text
    assert "the collision cover may be up to 27 mm larger than the meshes" in text and "\n" not in text


def test_a_start_inside_a_box_is_refused_naming_the_box_and_the_link_in_it(tmp_path, capsys):
    pytest.importorskip("mujoco")
    scenario = {
        "robot": {"model": "panda", "joint_margin": 0.05},
        "demonstration": {"file": "joints.csv"},
        "safe_set": {
            "avoid": [
                {"type": "sphere", "center": [0.5, 0.5, 0.5], "radius": 0.05},
                {"type": "box", "center": [0.103, 0.035, 0.696], "half_extents": [0.02, 0.02, 0.02]},
            ]
        },
    }
    path = write(tmp_path, scenario, start=PANDA_READY, goal=np.add(PANDA_READY, [0.5, 0, 0, 0, 0, 0, 0]))
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert "scene.yaml: start [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785] is not in the safe set" in err
    assert "worst term: the world's avoid[1] (box) against a sphere of panda_link5 (-77.6 mm" in err
    assert "the collision cover may be up to 32 mm larger than the meshes" in err
    assert "\n" not in err and not (tmp_path / "r.json").exists()


def test_a_goal_past_a_joint_limit_less_the_margin_is_refused_naming_the_joint(tmp_path, toy_models):
    # joint3's upper limit is 2.9 rad, less the margin 0.05: a goal at 2.88 is inside the limit but not the margin
    text = refused(tmp_path, SWEEP, goal=(1.0, -0.3, 2.88))
    assert "goal [1.0, -0.3, 2.88] is not in the safe set" in text
    assert "worst term: the upper limit of joint joint3 (-0.03 rad: q = 2.88 against 2.85" in text
    assert text.endswith("the limit less the joint margin), less the margin 0.005")  # h takes it off too


def test_a_start_with_the_tool_point_in_its_keep_out_is_refused_naming_the_tools_shape(tmp_path, toy_models):
    keep_out = {"avoid": [{"type": "sphere", "center": [0.35, -0.54, 0.27], "radius": 0.02}]}
    text = refused(tmp_path, {**SWEEP, "robot": {**SWEEP["robot"], "tool_safe_set": keep_out}})
    assert "start [-1.0, -0.3, 0.8] is not in the safe set" in text
    assert "worst term: the tool point's avoid[0] (sphere) (-1" in text


def test_without_the_robots_extra_a_robot_scenario_says_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "cdmp.robots", None)  # import fails, as without the extra
    path = write(tmp_path, SWEEP)
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(
        "robot: robot models need the optional extra; install it with pip install 'cdmp[robots]'"
    )
    assert "\n" not in err and not (tmp_path / "r.json").exists()


# ---------------------------------------------------------------- Cartesian demonstrations and goals
def write_cartesian(tmp_path, scenario, arm, start, goal, duration=1.0, edit=None):
    """A scenario whose demonstration is the tool-point path (``t,x,y,z``) of the joint motion from
    ``start`` to ``goal``; ``edit(P)`` may move its points first."""
    T, Q = min_jerk_demo(np.asarray(start, float), np.asarray(goal, float), duration=duration)
    P = arm.tool_point(NUMPY, Q)
    P = P if edit is None else edit(P)
    np.savetxt(tmp_path / "pen.csv", np.column_stack([T, P]), delimiter=",", header="t,x,y,z", comments="")
    path = tmp_path / "scene.yaml"
    demonstration = {"file": "pen.csv", "space": "cartesian"}
    path.write_text(
        yaml.safe_dump({**scenario, "demonstration": {**demonstration, **scenario.get("demonstration", {})}})
    )
    return path, T, P


TOY_START, TOY_GOAL = [-1.0, -0.3, 0.8], [1.0, -0.3, 0.8]
CARTESIAN = {**SWEEP, "start": TOY_START, "demonstration": {}}


def test_a_cartesian_gen3_demonstration_is_planned_through_the_ik_which_the_result_reports(tmp_path):
    pytest.importorskip("mujoco")
    from cdmp.robots import load_robot

    start, goal = GEN3_HOME + [-0.6, 0, 0, 0, 0, 0, 0], GEN3_HOME + [0.6, 0, 0, 0, 0, 0, 0]
    scenario = {**GEN3_REACH, "start": start.tolist(), "demonstration": {}}
    path, T, P = write_cartesian(tmp_path, scenario, load_robot("kinova_gen3"), start, goal, duration=2.0)
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["certified"], out["message"]
    ik = out["ik"]
    assert ik["samples"] == len(T) and ik["max_error"] <= 1e-6 and 0 <= ik["rms_error"] <= ik["max_error"]
    assert ik["at_limit"] is False and ik["tolerance"] == 1e-3 and "goal_error" not in ik
    tool = np.array(out["trajectory"]["tool"])
    np.testing.assert_allclose(tool[0], P[0], atol=1e-6)  # the arm starts where the pen path does
    assert np.linalg.norm(tool[-1] - P[-1]) < 0.01  # ... and ends near its end


def test_the_joint_demonstration_of_a_cartesian_one_puts_the_tool_on_every_sample(tmp_path, toy_models):
    path, T, P = write_cartesian(tmp_path, CARTESIAN, toy_arm(), TOY_START, TOY_GOAL)
    scenario = load_scenario(path)
    T_joint, Q = scenario.demonstration
    np.testing.assert_array_equal(T_joint, T)
    assert Q.shape == (len(T), 3)
    np.testing.assert_allclose(toy_arm().tool_point(NUMPY, Q), P, atol=1e-6)
    np.testing.assert_allclose(Q[0], TOY_START, atol=1e-6)  # the search starts at `start`
    assert scenario.ik["max_error"] <= 1e-6 and scenario.ik["samples"] == len(T)


def test_the_ik_keeps_a_cartesian_demonstration_inside_the_limits_less_every_margin_h_takes_off(
    tmp_path, toy_models
):
    # the path ends where the elbow would be past its limit (2.9 rad): the IK pins it there, less the
    # joint margin 0.05 and the safe set's margin 0.005 and blend 0.01, which h takes off that term
    # too (pinned at the joint margin alone, the goal was refused at h = -0.005)
    scenario = {**CARTESIAN, "demonstration": {"ik_tolerance": 0.05}}
    path, T, P = write_cartesian(tmp_path, scenario, toy_arm(), TOY_START, [1.0, -0.3, 2.95])
    loaded = load_scenario(path)
    _, Q = loaded.demonstration
    assert Q[:, 2].max() == pytest.approx(2.9 - 0.05 - 0.005 - 0.01, abs=1e-9)
    assert loaded.ik["at_limit"] and loaded.problem.safe_set.h(Q[-1:], [T[-1]])[0] > 0
    # a margin that leaves a joint no room empties the safe set, which says so (not the IK)
    empty = {**scenario, "safe_set": {**scenario["safe_set"], "margin": 10.0}}
    path, T, P = write_cartesian(tmp_path, empty, toy_arm(), TOY_START, [1.0, -0.3, 2.95])
    with pytest.raises(ScenarioError, match=r"start \[.*\] is not in the safe set \(h = -"):
        load_scenario(path)


def test_a_cartesian_goal_is_the_pose_the_ik_finds_for_it(tmp_path, toy_models):
    arm = toy_arm()
    target = arm.tool_point(NUMPY, np.array([[0.8, -0.2, 0.9]]))[0]
    path = write(tmp_path, {**SWEEP, "goal": {"position": target.tolist()}})
    scenario = load_scenario(path)
    goal = scenario.problem.dmp.goal
    assert np.linalg.norm(arm.tool_point(NUMPY, goal[None])[0] - target) <= 1e-6
    assert scenario.ik["goal_error"] <= 1e-6 and scenario.ik["samples"] == 0
    result = scenario.solve()
    assert result.to_dict()["ik"] == scenario.ik


def test_a_looser_ik_tolerance_accepts_a_point_just_out_of_reach_and_reports_the_miss(tmp_path, toy_models):
    arm = toy_arm()  # the tool is at most 0.7 m from the shoulder, 0.3 m above the base
    far = [0.0, 0.0, 0.3 + 0.705]
    text = refused(tmp_path, {**SWEEP, "goal": {"position": far}})
    assert "scene.yaml: goal.position [0, 0, 1.005] is out of reach" in text and "5.0 mm" in text
    scenario = load_scenario(
        write(
            tmp_path,
            {
                **SWEEP,
                "goal": {"position": far},
                "demonstration": {"file": "joints.csv", "ik_tolerance": 0.01},
            },
        )
    )
    assert scenario.ik["max_error"] == pytest.approx(0.005, abs=1e-6) and scenario.ik["tolerance"] == 0.01
    assert np.linalg.norm(arm.tool_point(NUMPY, scenario.problem.dmp.goal[None])[0] - far) == pytest.approx(
        0.005
    )


def test_an_unreachable_demonstration_sample_exits_2_naming_the_sample_and_writes_nothing(
    tmp_path, toy_models, capsys
):
    def stretch(P):
        P = P.copy()
        P[150:, :2] *= 3.0  # from t = 0.75 s the path leaves the arm's reach
        return P

    path, T, P = write_cartesian(tmp_path, CARTESIAN, toy_arm(), TOY_START, TOY_GOAL, edit=stretch)
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert f"scene.yaml: demonstration sample 150 (t = {T[150]:g} s) at [" in err
    assert "is out of reach: the IK's closest pose inside the joint limits puts the tool point" in err
    assert "(demonstration.ik_tolerance is 1 mm)" in err
    assert "\n" not in err and not (tmp_path / "r.json").exists()


@pytest.mark.parametrize(
    "change, demo, message",
    [
        (
            {"goal": {"position": [0.5, 0.0]}},
            {},
            "goal.position must have 3 coordinates (a tool point in the base frame, m), got 2",
        ),
        ({"goal": {"position": [5.0, 0.0, 0.3]}}, {}, "goal.position [5, 0, 0.3] is out of reach"),
        ({"goal": {"point": [0.5, 0.0, 0.3]}}, {}, "goal.point is not a known field (known: position)"),
        (
            {"demonstration": {"file": "joints.csv", "ik_tolerance": 0}},
            {},
            "demonstration.ik_tolerance must be > 0, got 0",
        ),
        (
            {"demonstration": {"file": "joints.csv", "space": "cartesian"}},
            {"start": (0.3, 0.0, 0.5, 0.0), "goal": (0.4, 0.0, 0.5, 0.0)},
            "demonstration has 4 coordinates, but a Cartesian one (space: cartesian) is a tool-point path "
            "t,x,y,z (base frame, m)",
        ),
        (
            {"demonstration": {"file": "joints.csv", "space": "xyz"}},
            {},
            "demonstration.space must be one of 'joint' or 'cartesian', got 'xyz'",
        ),
    ],
)
def test_bad_cartesian_input_is_refused_naming_the_field(tmp_path, toy_models, change, demo, message):
    text = refused(tmp_path, {**SWEEP, **change}, **demo)
    assert f"scene.yaml: {message}" in text and "\n" not in text


@pytest.mark.parametrize("goal", ["home", 0.5, True], ids=["a name", "a number", "a boolean"])
@pytest.mark.parametrize("robot", [True, False], ids=["robot", "no robot"])
def test_a_goal_of_the_wrong_type_exits_2_saying_which_forms_a_goal_takes(
    tmp_path, toy_models, capsys, goal, robot
):
    scenario = {**SWEEP, "goal": goal}
    if not robot:
        scenario.pop("robot")
    assert main(["solve", str(write(tmp_path, scenario)), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(
        "scene.yaml: goal must be a joint vector [q1, ..., qn] (without a robot: the point [x, y, ...]) "
        f"or a tool point {{position: [x, y, z]}}, got {goal!r}"
    )
    assert "\n" not in err and not (tmp_path / "r.json").exists()


@pytest.mark.parametrize(
    "change, message",
    [
        ({"goal": {"position": [0.5, 0.0, 0.0]}}, "goal.position needs a robot: block"),
        (
            {"demonstration": {"file": "joints.csv", "space": "joint"}},
            "demonstration.space joint needs a robot: block",
        ),
    ],
)
def test_without_a_robot_joint_space_and_cartesian_goals_are_refused(tmp_path, change, message):
    scenario = {key: value for key, value in {**SWEEP, **change}.items() if key != "robot"}
    text = refused(tmp_path, scenario)
    assert f"scene.yaml: {message}" in text and "\n" not in text


def test_without_a_robot_a_cartesian_demonstration_is_the_motion_itself(tmp_path):
    plain = {key: value for key, value in SWEEP.items() if key != "robot"}
    marked = {**plain, "demonstration": {"file": "joints.csv", "space": "cartesian"}}
    one, other = load_scenario(write(tmp_path, plain)), load_scenario(write(tmp_path, marked))
    np.testing.assert_array_equal(one.demonstration[1], other.demonstration[1])
    np.testing.assert_array_equal(one.problem.dmp.weights, other.problem.dmp.weights)
    assert one.ik is None and other.ik is None


def test_a_tool_point_path_given_as_joints_says_how_to_mark_it_cartesian(tmp_path):
    pytest.importorskip("mujoco")
    text = refused(tmp_path, GEN3_REACH, start=(0.3, 0.0, 0.5), goal=(0.4, 0.0, 0.5))
    assert "(a tool-point path t,x,y,z needs demonstration.space: cartesian)" in text


def write_columns(tmp_path, header, order, scenario=SWEEP, extra=0):
    """The SWEEP demonstration's joint columns written in ``order`` under ``header`` (names after
    ``t``), with ``extra`` columns of zeros after them."""
    T, Q = min_jerk_demo(np.array([-1.0, -0.3, 0.8]), np.array([1.0, -0.3, 0.8]), duration=1.0)
    return write_joint_scene(
        tmp_path, scenario, T, np.column_stack([Q[:, order], np.zeros((len(T), extra))]), header
    )


def test_a_demonstration_whose_header_names_the_joints_is_read_by_name_in_any_order(tmp_path, toy_models):
    positional = load_scenario(write_columns(tmp_path, ["q1", "q2", "q3"], [0, 1, 2])).demonstration[1]
    named = load_scenario(write_columns(tmp_path, ["joint3", "joint1", "joint2"], [2, 0, 1])).demonstration[1]
    np.testing.assert_array_equal(named, positional)


@pytest.mark.parametrize(
    "header, extra, message",
    [
        (
            ["joint1", "joint2", "q3"],
            0,
            "names joints of toy3 but not joint3 (its joints: joint1, joint2, joint3)",
        ),
        (["joint1", "joint1", "joint2"], 0, "column 'joint1' is given twice"),
        (
            ["joint1", "joint2", "joint3", "gripper"],
            1,
            "column 'gripper' is no joint of toy3 (its joints: joint1",
        ),
    ],
)
def test_a_header_that_names_some_joints_but_not_as_the_arm_has_them_is_refused(
    tmp_path, toy_models, header, extra, message
):
    with pytest.raises(ScenarioError) as err:
        load_scenario(write_columns(tmp_path, header, [0, 1, 2], extra=extra))
    assert f"scene.yaml: demonstration.file joints.csv{'' if 'names' in message else ':'} {message}" in str(
        err.value
    )


def test_a_pandas_recording_with_its_fingers_in_alphabetical_order_drops_the_held_fingers(tmp_path):
    """A joint-state recording lists the Panda's nine joints in its own (alphabetical) order; the
    fingers, held by the built-in model, are dropped and the arm's joints are read by name."""
    pytest.importorskip("mujoco")
    home = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    T, Q = min_jerk_demo(home, home + 0.3, duration=1.0)
    names = [f"panda_joint{i}" for i in range(1, 8)]
    recorded = ["panda_finger_joint1", "panda_finger_joint2", *names]
    ball = {"type": "sphere", "center": [0.8, 0.0, 0.2], "radius": 0.05}
    scenario = {
        "robot": {"model": "panda"},
        "demonstration": {"file": "joints.csv"},
        "safe_set": {"avoid": [ball]},
    }
    path = write_joint_scene(
        tmp_path, scenario, T, np.column_stack([np.full((len(T), 2), 0.04), Q]), recorded
    )
    np.testing.assert_array_equal(load_scenario(path).demonstration[1], Q)
