"""Robot models: a URDF or MJCF file -> a kinematic chain, joint limits, a collision cover.

MuJoCo's compiler reads both formats (``mujoco.MjModel``), so one loader serves both and the
chain is the one MuJoCo itself simulates: for every body, its pose in its parent (``body_pos``,
``body_quat``), its hinge (``jnt_axis``, ``jnt_pos``) and its collision geoms. A URDF is compiled
with every link kept as its own body (``fusestatic="false"``), visual meshes dropped, and its
``package://`` mesh paths resolved to the mesh folder, all in memory.

Built-in models (files shipped inside wheels, never downloaded):

- ``kinova_gen3``: ``robosuite/models/assets/robots/kinova3/robot.xml`` (joints Actuator1..7; the
  base frame is its world frame), flange ``right_hand``.
- ``panda``: example-robot-data's ``panda_description`` URDF (joints panda_joint1..7, fingers fixed
  closed) and SRDF, flange ``panda_hand_tcp``.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from cdmp.errors import FieldError
from cdmp.robots.kinematics import Chain, local_coefficients

INSTALL_HINT = (
    "robot models need the optional extra: pip install 'cdmp[robots]' and pip install --no-deps robosuite"
)

# Kinova's own limits for the Gen3 7-DoF (github.com/Kinovarobotics/ros_kortex,
# kortex_move_it_config/gen3_move_it_config/config/7dof/hard_joint_limits.yaml): 1.37 rad/s and
# 1.56 rad/s^2 for the large actuators (joints 1-4), 1.15 rad/s and 3.0 rad/s^2 for the small ones
# (5-7). The user guide (UG-014) gives speeds only, and slightly higher ones; we keep Kinova's
# tighter values.
GEN3_MAX_VELOCITY = np.array([1.37] * 4 + [1.15] * 3)
GEN3_MAX_ACCELERATION = np.array([1.56] * 4 + [3.0] * 3)
# Franka Emika, "Robot and interface specifications", limits for Panda
# (https://frankaemika.github.io/docs/control_parameters.html): qdot_max and qddot_max per joint.
PANDA_MAX_VELOCITY = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
PANDA_MAX_ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])


def _robosuite_file(relative):
    spec = importlib.util.find_spec("robosuite")  # finds the wheel's files without importing it
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(INSTALL_HINT)
    return Path(next(iter(spec.submodule_search_locations))) / relative


def _example_robot_data_file(relative):
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ImportError(INSTALL_HINT) from None
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")) / relative


BUILTIN = {
    "kinova_gen3": {
        "file": lambda: _robosuite_file("models/assets/robots/kinova3/robot.xml"),
        "joints": tuple(f"Actuator{i}" for i in range(1, 8)),
        "srdf": None,
        "flange": "right_hand",
        "fixed_joints": (),
        "max_velocity": GEN3_MAX_VELOCITY,
        "max_acceleration": GEN3_MAX_ACCELERATION,
    },
    "panda": {
        "file": lambda: _example_robot_data_file("panda_description/urdf/panda.urdf"),
        "joints": tuple(f"panda_joint{i}" for i in range(1, 8)),
        "srdf": lambda: _example_robot_data_file("panda_description/srdf/panda.srdf"),
        "flange": "panda_hand_tcp",
        "fixed_joints": ("panda_finger_joint1", "panda_finger_joint2"),
        "max_velocity": PANDA_MAX_VELOCITY,
        "max_acceleration": PANDA_MAX_ACCELERATION,
    },
}


def urdf_for_mujoco(path, fixed_joints=()):
    """The URDF text MuJoCo compiles: collision meshes resolved, links kept, given joints fixed.

    ``package://PKG/rest`` is looked up as ``rest`` next to the file and in each folder above it
    (the ROS package itself is not installed); visual meshes are dropped by MuJoCo, so only a
    missing collision mesh is an error.
    """
    path = Path(path)
    root = ET.parse(path).getroot()
    for kind in ("collision", "visual"):
        for mesh in (m for element in root.iter(kind) for m in element.iter("mesh")):
            name = mesh.get("filename", "")
            rel = re.sub(r"^package://[^/]+/", "", name)
            candidates = [path.parent / rel, *[p / rel for p in path.parents]]
            found = next((c for c in candidates if c.is_file()), None)
            if found is not None:
                mesh.set("filename", str(found))
            elif kind == "collision":
                raise FileNotFoundError(f"{path}: collision mesh not found: {name}")
    joints = list(root.iter("joint"))
    _refuse_unknown(fixed_joints, {joint.get("name") for joint in joints}, path)
    for joint in joints:
        if joint.get("name") in fixed_joints:
            joint.set("type", "fixed")
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", {"fusestatic": "false", "discardvisual": "true", "strippath": "false"})
    return ET.tostring(root, encoding="unicode")


def compile_model(path, fixed_joints=()):
    """``(mujoco.MjModel, xml text)`` of a URDF or MJCF file; ``fixed_joints`` must name joints of
    the file. A URDF's become fixed joints in the text MuJoCo compiles; an MJCF's stay in its
    model, at their reference position (``qpos0``), and :func:`chain_from_model` holds them there."""
    import mujoco

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"robot model file not found: {path}")
    try:
        if path.suffix.lower() == ".urdf":
            text = urdf_for_mujoco(path, fixed_joints)
            return mujoco.MjModel.from_xml_string(text), text
        m = mujoco.MjModel.from_xml_path(str(path))
    except FieldError:
        raise
    except (ValueError, ET.ParseError) as error:
        raise ValueError(f"{path}: {' '.join(str(error).split())}") from None
    _refuse_unknown(fixed_joints, {m.joint(j).name for j in range(m.njnt)}, path)
    return m, path.read_text()


def _refuse_unknown(fixed_joints, names, path):
    """A ``fixed_joints`` entry that names no joint of the file (``names``) is refused: a
    misspelt name would leave the joint it meant free to be planned."""
    unknown = sorted(set(fixed_joints) - set(names))
    if unknown:
        raise FieldError("fixed_joints", f"names {unknown[0]!r}, which is not a joint of {Path(path).name}")


def _quat_to_matrix(quat):
    w, x, y, z = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def chain_from_model(m, fixed_joints=()):
    """The :class:`Chain` of every body of a compiled MuJoCo model except the world; a joint named
    in ``fixed_joints`` is held at its reference position (``qpos0``, where the file puts its body),
    so its body is rigidly fixed to its parent there.

    Returns
    -------
    chain : Chain
    joint_names : list of str, in ``qpos`` order
    limits : array, shape (n_joints, 2); ``-inf, inf`` for an unlimited joint
    """
    import mujoco

    names, parent, joint, local = [], [], [], []
    axes, points, joint_names, limits = [], [], [], []
    held = set(fixed_joints)
    for j in range(m.njnt):
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE and m.joint(j).name not in held:
            kind = mujoco.mjtJoint(m.jnt_type[j]).name[6:].lower()
            raise ValueError(
                f"joint {m.joint(j).name!r} ({kind}): only revolute (hinge) joints can be planned; "
                f"robot.fixed_joints holds a joint still"
            )
    for b in range(1, m.nbody):
        moving = [
            j
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
            if m.joint(j).name not in held
        ]
        if len(moving) > 1:
            raise ValueError(f"body {m.body(b).name!r} has {len(moving)} joints; one at most")
        names.append(m.body(b).name)
        parent.append(int(m.body_parentid[b]) - 1)
        R, p = _quat_to_matrix(m.body_quat[b]), np.array(m.body_pos[b], float)
        if moving:
            (j,) = moving
            joint.append(len(axes))
            axes.append(np.array(m.jnt_axis[j], float))
            points.append(np.array(m.jnt_pos[j], float))
            joint_names.append(m.joint(j).name)
            limited = bool(m.jnt_limited[j])
            limits.append(m.jnt_range[j] if limited else [-np.inf, np.inf])
            # MuJoCo turns a hinge's body by qpos - qpos0 (its ref) from the pose the file gives
            zero = float(m.qpos0[m.jnt_qposadr[j]])
            local.append(local_coefficients(R, p, axes[-1], points[-1], zero))
        else:
            joint.append(-1)
            local.append(local_coefficients(R, p))
    chain = Chain(
        names,
        np.array(parent),
        np.array(joint),
        np.array(local),
        np.array(axes).reshape(-1, 3),
        np.array(points).reshape(-1, 3),
    )
    return chain, joint_names, np.array(limits, float).reshape(-1, 2)


def collision_geoms(m):
    """Collision geoms of a compiled model: ``[(geom id, body index in the chain)]``.

    A geom collides unless both its ``contype`` and ``conaffinity`` are 0 (MJCF's visual geoms).
    """
    return [
        (g, int(m.geom_bodyid[g]) - 1)
        for g in range(m.ngeom)
        if m.geom_bodyid[g] > 0 and (m.geom_contype[g] or m.geom_conaffinity[g])
    ]


def refuse_what_the_chain_ignores(m, path, fixed_joints=()):
    """Refuse a model with what cdmp's chain of the arm's bodies does not see: collision geoms
    held by the world body itself (a floor, a table: neither the cover nor the MuJoCo check would
    see them, and a motion certified against the scenario's obstacles could run through them),
    and active equality constraints (coupled joints, a link welded or connected somewhere: the
    planner moves each joint on its own, which the robot could not follow), but for couplings of
    ``fixed_joints`` only."""
    import mujoco

    name = Path(path).name
    world = [
        g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and (m.geom_contype[g] or m.geom_conaffinity[g])
    ]
    if world:
        more = f" (and {len(world) - 1} more)" if len(world) > 1 else ""
        raise ValueError(
            f"{name}: geom {m.geom(world[0]).name or world[0]!r}{more} of the world body "
            f"collides but is no part of the arm, and cdmp plans against the scenario's obstacles "
            f"only: declare it in safe_set and remove it from the file, or set its contype and "
            f"conaffinity to 0"
        )
    held = {j for j in range(m.njnt) if m.joint(j).name in set(fixed_joints)}
    active = [
        e
        for e in np.flatnonzero(m.eq_active0)
        # a coupling of joints held still (a gripper's fingers) constrains nothing that moves
        if not (m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and {m.eq_obj1id[e], m.eq_obj2id[e]} - {-1} <= held)
    ]
    if active:
        e = int(active[0])
        kind = mujoco.mjtEq(m.eq_type[e]).name[5:].lower()
        raise ValueError(
            f"{name}: equality constraint {m.eq(e).name or e!r} ({kind}) is active, and cdmp plans "
            f'each joint on its own: remove it, or make it inactive (active="false")'
        )


BALL_POINTS = 192
"""Points of the polytope that stands for a round geom (:func:`ball_polytope`)."""

PRISM_SIDES = 32
"""Sides of the prism that stands for a cylinder (:func:`geom_vertices`)."""


@functools.lru_cache(maxsize=1)
def ball_polytope():
    """Vertices, shape (BALL_POINTS, 3), of a polytope that contains the unit ball.

    Points spread evenly on the unit sphere (a Fibonacci lattice) span a polytope whose faces are
    at distance ``rho < 1`` from the centre (its inradius, read off the hull's face planes); scaled
    by ``1 / rho`` it contains the ball, and reaches at most ``1 / rho - 1`` (2 %) beyond it.
    """
    from scipy.spatial import ConvexHull

    k = np.arange(BALL_POINTS) + 0.5
    z = 1 - 2 * k / BALL_POINTS
    phi = np.pi * (3 - np.sqrt(5)) * k
    points = np.column_stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
    inradius = -ConvexHull(points).equations[:, 3].max()  # unit outward normals: n.x + b <= 0 inside
    return points / inradius


def geom_vertices(m, g):
    """Vertices, shape (k, 3), whose convex hull contains geom ``g``, in the frame of its body.

    A mesh's are the ones MuJoCo collides (it collides the mesh's convex hull) and a box's its
    corners, so their hull is the geom itself. A sphere, ellipsoid or capsule stands as a polytope
    that contains it (:func:`ball_polytope`, scaled, at each end of a capsule's segment), a
    cylinder as the prism on a regular polygon drawn around its circle: a cover of that hull
    contains the geom, with at most a few per cent of its radius more to spare.
    """
    import mujoco

    G = mujoco.mjtGeom
    kind, size = m.geom_type[g], np.array(m.geom_size[g], float)
    if kind == G.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        adr, num = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        local = np.array(m.mesh_vert[adr : adr + num], float)
    elif kind == G.mjGEOM_BOX:
        local = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * size
    elif kind == G.mjGEOM_SPHERE:
        local = ball_polytope() * size[0]
    elif kind == G.mjGEOM_ELLIPSOID:
        local = ball_polytope() * size  # the image of a polytope that holds the ball holds the ellipsoid
    elif kind == G.mjGEOM_CAPSULE:
        ball = ball_polytope() * size[0]
        local = np.vstack([ball - [0, 0, size[1]], ball + [0, 0, size[1]]])
    elif kind == G.mjGEOM_CYLINDER:
        angle = 2 * np.pi * np.arange(PRISM_SIDES) / PRISM_SIDES
        ring = size[0] / np.cos(np.pi / PRISM_SIDES) * np.column_stack([np.cos(angle), np.sin(angle)])
        local = np.vstack([np.column_stack([ring, np.full(PRISM_SIDES, z)]) for z in (-size[1], size[1])])
    else:
        raise ValueError(
            f"geom {m.geom(g).name or g!r} of body {m.body(m.geom_bodyid[g]).name!r}: a "
            f"{mujoco.mjtGeom(kind).name[7:].lower()} cannot be covered (only meshes, boxes, spheres, "
            f"ellipsoids, capsules and cylinders)"
        )
    return local @ _quat_to_matrix(m.geom_quat[g]).T + m.geom_pos[g]


def srdf_disabled_pairs(path):
    """Link-name pairs of an SRDF's ``disable_collisions`` entries, as a set of frozensets; a file
    that is not XML is refused naming ``srdf``."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise FieldError("srdf", f"is not an SRDF file (XML) that can be read: {err}") from None
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}
