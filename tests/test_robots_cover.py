"""Sphere covers: every triangle of every link's (subdivided) convex hull lies inside one ball,
so the cover contains the link's collision geometry; self-collision pairs leave out the links
that always touch."""

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("trimesh")

from cdmp.robots import cover, load_robot
from cdmp.robots.model import (
    BUILTIN,
    chain_from_model,
    compile_model,
)
from cdmp.robots.robot import cover_file, link_vertices
from cdmp.shapes import NUMPY

MODELS = ["kinova_gen3", "panda"]


def builtin_link_vertices(name):
    """The vertices of each link's collision geometry of built-in model ``name``."""
    m, _ = compile_model(BUILTIN[name]["file"](), BUILTIN[name]["fixed_joints"])
    chain, _, _ = chain_from_model(m)
    return link_vertices(m, chain)


@pytest.mark.parametrize("name", MODELS)
def test_every_hull_triangle_of_every_link_lies_inside_one_ball_of_the_stored_cover(name):
    data = json.loads(cover_file(name).read_text())
    links = builtin_link_vertices(name)
    assert set(data["links"]) == set(links)
    for link, vertices in links.items():
        hull = cover.hull_mesh(vertices)
        triangles = cover.surface_triangles(hull, data["max_edge"])
        balls = data["links"][link]
        owner = cover.covering_ball(triangles, np.array(balls["centers"]), np.array(balls["radii"]))
        assert np.all(owner >= 0), f"{name} {link}: {np.sum(owner < 0)} triangles uncovered"


@pytest.mark.parametrize("name", MODELS)
def test_every_hull_vertex_and_random_surface_point_is_inside_the_cover(name):
    data = json.loads(cover_file(name).read_text())
    rng = np.random.default_rng(0)
    for link, vertices in builtin_link_vertices(name).items():
        hull = cover.hull_mesh(vertices)
        w = rng.dirichlet(np.ones(3), size=len(hull.triangles))
        points = np.vstack([hull.vertices, np.einsum("tv,tvi->ti", w, hull.triangles)])
        c, r = np.array(data["links"][link]["centers"]), np.array(data["links"][link]["radii"])
        gap = (np.linalg.norm(points[:, None] - c[None], axis=-1) - r[None]).min(axis=1)
        assert gap.max() <= 0, f"{name} {link}"


def test_all_vertices_inside_the_union_do_not_pass_the_criterion():
    """A long box whose 8 corners are in two balls at its ends: the middle of its faces is in
    neither ball, and the one-ball-per-triangle criterion says so."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)])
    centers, radii = np.array([[-1.0, 0, 0], [1.0, 0, 0]]), np.array([0.2, 0.2])
    assert np.all((np.linalg.norm(corners[:, None] - centers[None], axis=-1) <= radii).any(axis=1))
    triangles = cover.surface_triangles(cover.hull_mesh(corners), max_edge=0.1)
    assert np.any(cover.covering_ball(triangles, centers, radii) < 0)


def test_generated_cover_of_a_box_passes_the_criterion_and_bounds_its_excess():
    corners = np.array([[x, y, z] for x in (-0.2, 0.2) for y in (-0.05, 0.05) for z in (-0.03, 0.03)])
    centers, radii = cover.cover_hull(corners, max_edge=0.01, target_excess=0.03)
    hull = cover.hull_mesh(corners)
    assert np.all(cover.covering_ball(cover.surface_triangles(hull, 0.01), centers, radii) >= 0)
    bound = cover.excess_bound(hull, centers, radii)
    # a point on each ball farthest along +y is that far outside the box's face y = 0.05
    assert np.all(centers[:, 1] + radii - 0.05 <= bound + 1e-12)


def test_panda_self_pairs_leave_out_adjacent_links_and_the_srdf_disabled_pairs():
    robot = load_robot("panda")
    names = robot.link_names
    pairs = {frozenset((names[a], names[b])) for a, b in robot.self_link_pairs}
    assert frozenset(("panda_link1", "panda_link2")) not in pairs  # adjacent
    assert frozenset(("panda_link0", "panda_link3")) not in pairs  # SRDF: never collide
    assert frozenset(("panda_hand", "panda_link7")) not in pairs  # rigidly joined
    assert frozenset(("panda_link1", "panda_link5")) in pairs
    assert frozenset(("panda_link0", "panda_hand")) in pairs
    i, j = robot.self_pairs.T
    assert np.all(i < j)
    assert {
        frozenset((names[a], names[b])) for a, b in zip(robot.sphere_link[i], robot.sphere_link[j])
    } == pairs


def test_gen3_self_pairs_leave_out_adjacent_links_only():
    robot = load_robot("kinova_gen3")
    names = robot.link_names
    pairs = {frozenset((names[a], names[b])) for a, b in robot.self_link_pairs}
    assert frozenset(("HalfArm1_Link", "HalfArm2_Link")) not in pairs
    assert frozenset(("fixed_base_link", "forearm_link")) in pairs
    assert len(pairs) == len(names) * (len(names) - 1) // 2 - (len(names) - 1)


def test_tool_capsule_is_covered_by_its_own_spheres():
    robot = load_robot("kinova_gen3", tool=[0.0, 0.0, 0.12], tool_radius=0.01)
    mine = robot.sphere_link == robot.link_names.index("tool")
    c, r = robot.sphere_local[mine], robot.radii[mine]
    rng = np.random.default_rng(0)
    axial = rng.uniform(0, 0.12, 2000)
    radial = rng.normal(size=(2000, 2))
    radial *= (0.01 * np.sqrt(rng.uniform(size=2000)) / np.linalg.norm(radial, axis=1))[:, None]
    points = np.column_stack([radial, axial])
    assert np.all((np.linalg.norm(points[:, None] - c[None], axis=-1) <= r[None]).any(axis=1))


@pytest.mark.parametrize(
    "name,home",
    [
        ("kinova_gen3", [0, 0.26, 3.14, -2.27, 0, 0.96, 1.57]),
        ("panda", [0, -0.785, 0, -2.356, 0, 1.571, 0.785]),
    ],
)
def test_no_self_pair_of_spheres_overlaps_at_the_home_pose(name, home):
    """A start at the robot's home pose is not refused for self-collision of the cover."""
    robot = load_robot(name)
    c = robot.centers(NUMPY, np.array([home]))[0]
    i, j = robot.self_pairs.T
    assert np.all(np.linalg.norm(c[i] - c[j], axis=1) > robot.radii[i] + robot.radii[j])


ROUND_MJCF = """<mujoco model="round">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base"><geom type="cylinder" size="0.05 0.05" pos="0 0 0.05"/>
      <body name="upper" pos="0 0 0.1"><joint name="shoulder" axis="0 1 0" range="-1.5 1.5"/>
        <geom type="capsule" size="0.025 0.175" pos="0 0 0.2"/>
        <geom type="sphere" size="0.035" pos="0 0 0.4"/>
        <body name="lower" pos="0 0 0.4"><joint name="elbow" axis="0 1 0" range="-2 2"/>
          <geom type="cylinder" size="0.02 0.13" pos="0 0 0.15"/>
          <geom type="ellipsoid" size="0.03 0.02 0.02" pos="0 0 0.3" euler="0 0.4 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
"""A two-link arm of round geoms (cylinders, a capsule, a sphere, an ellipsoid), as a user's own
MJCF might be."""


def round_surface_points(m, d, g, rng, count=400):
    """Points on the surface of MuJoCo geom ``g`` as MuJoCo places it (``d.geom_xpos``,
    ``d.geom_xmat``), from each primitive's own parametrisation."""
    import mujoco

    G = mujoco.mjtGeom
    kind, size = m.geom_type[g], m.geom_size[g]
    u = rng.normal(size=(count, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if kind == G.mjGEOM_SPHERE:
        local = size[0] * u
    elif kind == G.mjGEOM_ELLIPSOID:
        local = size[:3] * u
    elif kind == G.mjGEOM_CAPSULE:
        local = size[0] * u + np.where(u[:, 2:] > 0, 1, -1) * [0, 0, size[1]]
        local[: count // 2, 2] = rng.uniform(-size[1], size[1], count // 2)  # the side
        ring = u[: count // 2, :2] / np.linalg.norm(u[: count // 2, :2], axis=1, keepdims=True)
        local[: count // 2, :2] = size[0] * ring
    else:  # a cylinder: its side, and its caps out to the rim
        angle = rng.uniform(0, 2 * np.pi, count)
        radius = np.where(np.arange(count) % 2 == 0, size[0], size[0] * np.sqrt(rng.uniform(size=count)))
        height = np.where(np.arange(count) % 2 == 0, rng.uniform(-size[1], size[1], count), size[1])
        height = np.where(np.arange(count) % 4 == 3, -size[1], height)
        local = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), height])
    return d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T


def test_a_cover_of_round_geoms_contains_each_of_them_in_every_pose(tmp_path):
    import mujoco

    path = tmp_path / "round.xml"
    path.write_text(ROUND_MJCF)
    robot = load_robot(str(path))
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    for q in rng.uniform(robot.lower, robot.upper, size=(5, 2)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        balls = robot.centers(NUMPY, q[None])[0]
        for g in range(m.ngeom):
            points = round_surface_points(m, d, g, rng)
            gap = (np.linalg.norm(points[:, None] - balls[None], axis=-1) - robot.radii[None]).min(axis=1)
            assert gap.max() <= 0, f"geom {g} ({mujoco.mjtGeom(m.geom_type[g]).name}) sticks out"


def test_the_polytope_standing_for_a_ball_contains_it():
    """A convex polytope holds the unit ball iff its support function is at least 1 in every
    direction; a polytope on points of the sphere itself (unscaled) would not."""
    from cdmp.robots.model import ball_polytope

    u = np.random.default_rng(2).normal(size=(200_000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert (u @ ball_polytope().T).max(axis=1).min() >= 1
    assert np.linalg.norm(ball_polytope(), axis=1).max() <= 1.03  # and reaches little beyond it


def test_a_geom_that_cannot_be_covered_is_refused_naming_it(tmp_path):
    path = tmp_path / "field.xml"
    path.write_text(
        '<mujoco><asset><hfield name="bumps" nrow="3" ncol="3" size="0.1 0.1 0.02 0.01"/></asset>'
        '<worldbody><body name="b"><joint name="j" axis="0 0 1" range="-1 1"/>'
        '<geom name="bumps" type="hfield" hfield="bumps"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ValueError, match="geom 'bumps' of body 'b': a hfield cannot be covered") as error:
        load_robot(str(path))
    assert "\n" not in str(error.value)


def test_an_arm_of_round_geoms_is_planned_clear_of_an_obstacle_on_its_real_geoms(tmp_path):
    """``cdmp solve`` on the round arm: its nominal swing takes its cover into a ball above it, the
    plan is certified, and MuJoCo's distances between its own geoms and the ball stay positive."""
    from conftest import min_jerk_demo, nominal_min_h, write_joint_scene

    from cdmp.cli import main
    from cdmp.robots.mujoco_check import check_motion
    from cdmp.scenario import load_scenario

    (tmp_path / "round.xml").write_text(ROUND_MJCF)
    ball = {"type": "sphere", "center": [0.0, 0.0, 0.85], "radius": 0.05}
    scenario = {
        "robot": {"mjcf": "round.xml"},
        "demonstration": {"file": "joints.csv"},
        "safe_set": {"avoid": [ball]},
    }
    T, Q = min_jerk_demo(np.array([-0.5, 0.3]), np.array([0.5, 0.3]), duration=1.0)
    path = write_joint_scene(tmp_path, scenario, T, Q)
    loaded = load_scenario(path)
    assert nominal_min_h(loaded.problem) < 0
    assert main(["solve", str(path), "--out", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["certified"]
    t, q = np.array(out["trajectory"]["t"]), np.array(out["trajectory"]["y"])
    report = check_motion(loaded.robot, t, q, loaded.problem.safe_set.world.avoid)
    assert report["min_distance"] > 0 and report["joint_limit_violation"] == 0
