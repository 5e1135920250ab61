"""Loading robots: built-in models, limits from the files, data-sheet limits, clear errors."""

import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("trimesh")

from cdmp.robots import load_robot
from cdmp.shapes import NUMPY


def test_gen3_joints_and_limits_come_from_its_mjcf():
    robot = load_robot("kinova_gen3")
    assert robot.joint_names == [f"Actuator{i}" for i in range(1, 8)]
    assert robot.upper[[1, 3, 5]] == pytest.approx([2.41, 2.66, 2.23])
    assert np.all(np.isinf(robot.upper[[0, 2, 4, 6]]))  # continuous joints
    assert robot.max_velocity == pytest.approx([1.37] * 4 + [1.15] * 3)
    assert robot.max_acceleration == pytest.approx([1.56] * 4 + [3.0] * 3)


def test_panda_joints_limits_and_data_sheet_rates():
    robot = load_robot("panda")
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert robot.lower[3] == pytest.approx(-3.0718) and robot.upper[5] == pytest.approx(3.7525)
    assert robot.max_acceleration == pytest.approx([15, 7.5, 10, 12.5, 15, 20, 20])


TWO_LINK_URDF = """<robot name="two">
  <link name="base"><collision><origin xyz="0 0 0.05"/><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="upper"><collision><origin xyz="0 0 0.2"/><geometry><box size="0.05 0.05 0.4"/></geometry></collision></link>
  <link name="lower"><collision><origin xyz="0 0 0.15"/><geometry><box size="0.04 0.04 0.3"/></geometry></collision></link>
  <link name="flange"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="continuous"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/></joint>
  <joint name="tip" type="fixed"><parent link="lower"/><child link="flange"/><origin xyz="0 0 0.3"/></joint>
</robot>
"""


def test_a_urdf_by_path_is_loaded_with_its_limits_a_cover_and_an_override(tmp_path):
    path = tmp_path / "two.urdf"
    path.write_text(TWO_LINK_URDF)
    robot = load_robot(str(path), tool=[0, 0, 0.05], upper=[1.0, 2.0])
    assert robot.joint_names == ["shoulder", "elbow"]
    assert robot.lower[0] == pytest.approx(-1.5) and np.isneginf(robot.lower[1])
    assert robot.upper == pytest.approx([1.0, 2.0])
    assert robot.link_names == ["base", "upper", "lower", "tool"]
    assert robot.tool_point(NUMPY, np.zeros((1, 2)))[0] == pytest.approx([0, 0, 0.85])
    # the base is two joints from the lower link and from the tool on it: the only self pairs
    assert robot.self_link_pairs == [(0, 2), (0, 3)] and robot.max_velocity is None
    # loading the same file again reuses its generated cover
    from cdmp.robots.robot import _generated_covers

    hits = _generated_covers.cache_info().hits
    links = robot.sphere_link != robot.link_names.index("tool")
    assert np.array_equal(load_robot(str(path)).radii, robot.radii[links])
    assert _generated_covers.cache_info().hits == hits + 1


def test_a_generated_cover_is_kept_on_disk_and_read_back_only_where_it_is_proved_again(tmp_path, monkeypatch):
    from cdmp.robots import robot as robots

    monkeypatch.setenv("CDMP_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "two.urdf"
    path.write_text(TWO_LINK_URDF)
    made = load_robot(str(path))
    (saved,) = (tmp_path / "cache").glob("*.npy")
    generate, generated = robots.link_covers, []
    monkeypatch.setattr(robots, "link_covers", lambda *args: generated.append(1) or generate(*args))
    robots._generated_covers.cache_clear()  # as in a new process: read from the file
    again = load_robot(str(path))
    assert generated == [] and np.array_equal(again.radii, made.radii)
    assert np.array_equal(again.sphere_link, made.sphere_link)
    # a file whose balls no longer contain the meshes (damaged, or edited) is not believed
    rows = np.load(saved)
    rows[:, 4] *= 0.9
    np.save(saved, rows)
    robots._generated_covers.cache_clear()
    assert np.array_equal(load_robot(str(path)).radii, made.radii) and generated == [1]


def test_unknown_model_is_refused_in_one_line():
    with pytest.raises(ValueError, match="kinova_gen3, panda or a .urdf") as error:
        load_robot("ur5")
    assert "\n" not in str(error.value)


def test_missing_model_file_is_refused():
    with pytest.raises(FileNotFoundError, match="not found"):
        load_robot("/nonexistent/arm.urdf")


def test_missing_collision_mesh_is_refused_in_one_line_naming_it(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(
        '<robot name="a"><link name="b"><collision><geometry>'
        '<mesh filename="package://arm/meshes/gone.stl"/></geometry></collision>'
        "</link></robot>"
    )
    with pytest.raises(FileNotFoundError, match="collision mesh not found: package://arm/meshes/gone.stl"):
        load_robot(str(path))


def test_without_the_robots_extra_the_error_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "trimesh", None)  # import trimesh now fails
    with pytest.raises(ImportError, match=r"pip install 'cdmp\[robots\]'") as error:
        load_robot("panda")
    assert "\n" not in str(error.value)


def test_a_builtin_file_given_by_path_reuses_its_stored_cover_and_data_sheet_rates():
    from cdmp.robots.model import BUILTIN

    by_name = load_robot("panda")
    by_path = load_robot(
        str(BUILTIN["panda"]["file"]()), fixed_joints=["panda_finger_joint1", "panda_finger_joint2"]
    )
    assert np.array_equal(by_path.radii, by_name.radii)
    assert by_path.joint_names == by_name.joint_names
    # the same robot: its makers' rates too
    assert np.array_equal(by_path.max_velocity, by_name.max_velocity)
    assert np.array_equal(by_path.max_acceleration, by_name.max_acceleration)


def test_fixed_joints_must_name_joints_of_the_file_and_are_held_in_a_urdf_and_an_mjcf():
    from cdmp.errors import FieldError
    from cdmp.robots.model import BUILTIN

    with pytest.raises(FieldError, match=r"fixed_joints names 'panda_finger_joint3', which is not a joint"):
        load_robot("panda", fixed_joints=["panda_finger_joint1", "panda_finger_joint3"])
    with pytest.raises(
        FieldError, match=r"fixed_joints names 'Actuator8', which is not a joint of robot.xml"
    ):
        load_robot("kinova_gen3", fixed_joints=["Actuator8"])
    # an MJCF's held joint is no joint of the plan: its body is fixed where the file puts it
    held = load_robot("kinova_gen3", fixed_joints=["Actuator7"])
    assert held.joint_names == [f"Actuator{i}" for i in range(1, 7)]
    # and so are its data-sheet rates, by joint name
    assert held.max_velocity == pytest.approx([1.37] * 4 + [1.15] * 2)
    assert held.max_acceleration == pytest.approx([1.56] * 4 + [3.0] * 2)
    assert (
        load_robot(str(BUILTIN["kinova_gen3"]["file"]())).joint_names == load_robot("kinova_gen3").joint_names
    )


def test_a_tool_is_mounted_where_the_arm_stops_branching_unless_a_flange_is_named():
    from cdmp.errors import FieldError
    from cdmp.robots.model import BUILTIN

    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    panda = str(BUILTIN["panda"]["file"]())
    # the Panda's URDF lists its fingers last; the hand is where the chain branches into them
    assert load_robot(panda, fixed_joints=fingers).flange == "panda_hand"
    assert load_robot(str(BUILTIN["kinova_gen3"]["file"]())).flange == "right_hand"
    tcp = load_robot(panda, tool=[0, 0, 0.1], fixed_joints=fingers, flange="panda_hand_tcp")
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    same = load_robot("panda", tool=[0, 0, 0.1]).tool_point(NUMPY, q)
    assert np.allclose(tcp.tool_point(NUMPY, q), same, atol=1e-12)
    with pytest.raises(
        FieldError, match=r"flange names no link of panda.urdf: 'panda_hnd' \(its links: panda_link0,"
    ):
        load_robot(panda, fixed_joints=fingers, flange="panda_hnd")


def test_a_model_whose_world_body_holds_collision_geoms_is_refused_naming_one(tmp_path):
    """A floor or table in the file's world body is no part of the arm: cdmp would neither avoid
    it nor check it, so it must be declared in the scenario instead; a visual one is fine."""
    arm = (
        '<body name="b" pos="0 0 0.1"><joint name="j" axis="0 1 0" range="-1 1"/>'
        '<geom type="box" size="0.02 0.02 0.1" pos="0 0 0.1"/></body>'
    )
    path = tmp_path / "scene.xml"
    path.write_text(
        f'<mujoco><worldbody><geom name="floor" type="plane" size="1 1 0.1"/>'
        f'<geom name="table" type="box" size="0.3 0.3 0.01" pos="0.5 0 0"/>{arm}</worldbody></mujoco>'
    )
    with pytest.raises(
        ValueError, match=r"scene.xml: geom 'floor' \(and 1 more\) of the world body"
    ) as error:
        load_robot(str(path))
    assert "\n" not in str(error.value) and "declare it in safe_set" in str(error.value)
    path.write_text(
        f'<mujoco><worldbody><geom name="floor" type="plane" size="1 1 0.1" contype="0" conaffinity="0"/>'
        f"{arm}</worldbody></mujoco>"
    )
    assert load_robot(str(path)).joint_names == ["j"]


def test_a_model_with_an_active_equality_constraint_is_refused_naming_it(tmp_path):
    """Coupled joints (or a link welded somewhere) cannot move as the planner moves them, each on
    its own; the same constraint made inactive is accepted."""
    text = (
        '<mujoco><worldbody><body name="b" pos="0 0 0.1"><joint name="j" axis="0 1 0" range="-1 1"/>'
        '<geom type="box" size="0.02 0.02 0.1" pos="0 0 0.1"/><body name="c" pos="0 0 0.2">'
        '<joint name="k" axis="0 1 0" range="-1 1"/><geom type="box" size="0.02 0.02 0.1" pos="0 0 0.1"/>'
        '</body></body></worldbody><equality><joint name="couple" joint1="j" joint2="k"{}/></equality></mujoco>'
    )
    path = tmp_path / "coupled.xml"
    path.write_text(text.format(""))
    with pytest.raises(
        ValueError, match=r"coupled.xml: equality constraint 'couple' \(joint\) is active"
    ) as error:
        load_robot(str(path))
    assert "\n" not in str(error.value)
    path.write_text(text.format(' active="false"'))
    assert load_robot(str(path)).joint_names == ["j", "k"]


GRIPPER_MJCF = """<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="base"><geom type="box" size="0.05 0.05 0.05"/>
      <body name="arm" pos="0 0 0.1"><joint name="swing" axis="0 1 0" range="-1 1" ref="0.2"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.03"/>
        <body name="hand" pos="0 0 0.35"><geom type="box" size="0.04 0.02 0.02"/>
          <body name="left" pos="0.02 0 0.04"><joint name="left" type="slide" axis="1 0 0" range="0 0.04" ref="0.01"/>
            <geom type="box" size="0.005 0.01 0.02"/></body>
          <body name="right" pos="-0.02 0 0.04"><joint name="right" type="slide" axis="-1 0 0" range="0 0.04"/>
            <geom type="box" size="0.005 0.01 0.02"/></body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality><joint joint1="left" joint2="right"/></equality>
</mujoco>
"""
"""An arm with a two-finger gripper, as robot MJCF files have them: the fingers are slide joints
coupled by an equality constraint."""


def test_an_mjcfs_gripper_joints_are_refused_unless_held_still_and_then_the_fingers_ride_fixed(tmp_path):
    import mujoco

    path = tmp_path / "gripper.xml"
    path.write_text(GRIPPER_MJCF)
    with pytest.raises(
        ValueError, match=r"joint 'left' \(slide\): only revolute .* robot.fixed_joints holds"
    ):
        load_robot(str(path))
    robot = load_robot(str(path), fixed_joints=["left", "right"])
    assert robot.joint_names == ["swing"]
    # the fingers are rigidly joined to the hand: no self pair between them and it
    names = robot.link_names
    assert not {frozenset((names[a], names[b])) for a, b in robot.self_link_pairs} & {
        frozenset(("hand", "left")),
        frozenset(("hand", "right")),
        frozenset(("left", "right")),
    }
    # the frames equal MuJoCo's with the fingers at their reference positions
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    for q in (-0.7, 0.0, 0.9):
        d.qpos[m.jnt_qposadr[m.joint("swing").id]] = q
        mujoco.mj_kinematics(m, d)
        R, p = robot.link_frames(np.array([[q]]))
        assert (
            np.abs(p[0] - d.xpos[1:]).max() < 1e-12
            and np.abs(R[0] - d.xmat[1:].reshape(-1, 3, 3)).max() < 1e-12
        )
    # a coupling of a joint that moves is still refused
    path.write_text(GRIPPER_MJCF.replace('joint1="left" joint2="right"', 'joint1="swing" joint2="right"'))
    with pytest.raises(ValueError, match="equality constraint 0 \\(joint\\) is active"):
        load_robot(str(path), fixed_joints=["left", "right"])


def test_the_gripper_arm_is_planned_past_a_ball_with_its_fingers_held_and_checked_on_its_geoms(tmp_path):
    """``cdmp solve`` with the fingers held: certified, and MuJoCo's check, which leaves the held
    joints at their reference positions in the file's model, finds the fingers clear too."""
    import json

    from conftest import min_jerk_demo, nominal_min_h, write_joint_scene

    from cdmp.cli import main
    from cdmp.scenario import load_scenario

    (tmp_path / "gripper.xml").write_text(GRIPPER_MJCF)
    ball = {"type": "sphere", "center": [0.0, 0.0, 0.55], "radius": 0.03}
    scenario = {
        "robot": {"mjcf": "gripper.xml", "fixed_joints": ["left", "right"]},
        "demonstration": {"file": "joints.csv"},
        "safe_set": {"avoid": [ball]},
    }
    T, Q = min_jerk_demo(np.array([-0.6]), np.array([0.6]), duration=1.0)
    path = write_joint_scene(tmp_path, scenario, T, Q, header=["swing"])
    # the nominal swing passes the fingers under the ball
    assert nominal_min_h(load_scenario(path).problem) < 0.01
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["certified"] and out["robot"]["fixed_joints"] == ["left", "right"]
    check = out["mujoco_check"]
    assert check["ok"] and check["min_distance"] > 0 and check["executed"]["min_distance"] > 0
    assert check["where"]["geoms"][0].startswith(("left", "right"))  # the fingers pass closest
