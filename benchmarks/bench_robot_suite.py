"""An audit of whole-arm certificates on generated robot scenes nobody has seen: each scene is
solved by ``cdmp solve`` in a new process, and every certified joint trajectory is replayed by an
independent MuJoCo checker on the models' real meshes.

Scenes (seeded) for the Kinova Gen3, the Franka Panda, ``round7``, an arm of round primitives
loaded by path (``models/round7.xml``), and ``gripper7``, the same with reference angles on three
hinges and a held two-finger gripper (``models/gripper7.xml``), and with ``--random-arms K``, K
random 7-joint arms of round geoms (:func:`random_arm_mjcf`): a joint demonstration (a
minimum-jerk-timed curve through two or three random poses inside the joint limits, clear of the
arm itself on its meshes) and obstacles placed with MuJoCo so that the nominal motion's arm passes
a few centimetres from them or through them: boxes, spheres, capsules, walls and tables (large
boxes), two obstacles, a moving ball or box, a joint limit tightened (``joint_margin``) so that the
nominal motion breaks it, a tool with an obstacle near it, a box workspace for the whole arm whose
face cuts the nominal motion, a tool point kept between two planes that the nominal tool path
leaves (and off a ball on it); and scenes that must be refused (a start in collision, a start
outside the joint limits: exit 2, one line) or must not be certified (an obstacle covering the
goal pose).

The checker imports nothing from cdmp: it loads the model files themselves (robosuite's
``kinova3/robot.xml``; example-robot-data's Panda URDF with its fingers fixed closed and its SRDF's
disabled pairs; round7's MJCF as it is, gripper7's with its held joints deleted), adds the scenario's obstacles (read from the YAML) as MuJoCo geoms on mocap
bodies, and a workspace box as six boxes beyond its faces, replays the exported 1 kHz ``q`` and
takes ``mj_geomDistance`` of every robot geom / obstacle pair and every allowed self pair, the
joint-limit violations against the model's limits and against the scenario's tightened ones, and
the tool point (the flange's pose in MuJoCo times the tool offset) against the exact shapes of the
tool's safe set. A false certificate is a certified motion with a penetration (< 0), a limit
violation (> 1e-9 rad) or a tool point closer than its safe set's margin. Findings are appended to
``/work/audit_findings/FINDINGS.md`` with their scene files kept there.

    python benchmarks/bench_robot_suite.py [--n 20] [--seed 0] [--out DIR] [--collocation] [--kinds K,...]
        [--arms A,...] [--random-arms K]

(``--n`` scenes per robot; about 8 s per scene with the exact method on the shared 2-core
machine; ``--collocation`` adds 2-3 minutes per scene, where joint-space collocation builds its NLP
over every term and then runs into its time limit.)
"""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import yaml

DISTMAX = 0.1  # distances beyond it are reported as it (m)
TOOL_RADIUS = 0.01  # the tool rod's radius, as cdmp's documentation states it (m)
# start and goal poses this far from obstacles, and from themselves (the covers exceed the meshes
# by up to 43 mm, 27 mm on the Gen3, whose forearm and second wrist link are never more than 58 mm apart)
CLEAR_ENDS = 0.06
SELF_ENDS = 0.045
FINDINGS = Path("/work/audit_findings")
findings = [FINDINGS]  # the folder in use (--findings)
OBSTACLES = ("box", "sphere", "capsule", "wall", "table", "two", "moving", "limit", "tool", "fold")
SETS = ("workspace", "pen", "cartesian")
"""The arm kept inside a box; the tool point kept in a slab (and off a ball); a ball or box by a
link with the demonstration a tool-point path (``space: cartesian``) that cdmp's IK turns into
joint angles."""
VALID = OBSTACLES + SETS
REFUSED = ("start collides", "start outside")
KINDS = OBSTACLES + ("moving late",) + REFUSED + ("goal covered",) + SETS
"""Kinds of scenes, in the order generated (scene ``i`` is of kind ``i`` modulo their number); the
audits up to seed 161 ran without :data:`SETS` (``--kinds`` with the others reproduces them)."""
TAIL = 60.0  # moving obstacles: the goal pose is checked this long after the exported motion (s)


# ---------------------------------------------------------------------------------- the models
def _panda_spec():
    robots = Path(
        importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
    )
    urdf = (robots / "panda_description/urdf/panda.urdf").read_text()
    urdf = urdf.replace("package://example-robot-data/robots/", f"{robots}/")
    urdf = re.sub(r"<visual>.*?</visual>", "", urdf, flags=re.S)  # .dae meshes, not for collision
    urdf = re.sub(r'(<joint name="panda_finger_joint[12]" type=")prismatic', r"\1fixed", urdf)
    # keep every link a body of its own, so that the SRDF's pairs can be read by link name
    compiler = '<mujoco><compiler fusestatic="false" strippath="false" discardvisual="true"/></mujoco>'
    urdf = re.sub(r"(<robot [^>]*>)", r"\1" + compiler, urdf, count=1)
    srdf = (robots / "panda_description/srdf/panda.srdf").read_text()
    disabled = {
        frozenset(p) for p in re.findall(r'<disable_collisions link1="([^"]+)" link2="([^"]+)"', srdf)
    }
    return mujoco.MjSpec.from_string(urdf), disabled


def _gen3_spec():
    folder = importlib.util.find_spec("robosuite").submodule_search_locations[0]  # not imported
    return mujoco.MjSpec.from_file(f"{folder}/models/assets/robots/kinova3/robot.xml"), set()


ROUND7 = Path(__file__).resolve().parent / "models" / "round7.xml"
"""A 7-joint arm of our own whose links are round MuJoCo primitives (cylinders, capsules, spheres,
an ellipsoid), loaded by path (``robot: {mjcf: ...}``): cdmp generates its cover, flange and
speed bounds from the file, as for any user's model."""


ROUND_JOINTS = [f"j{i}" for i in range(1, 8)]
"""The joints of round7, gripper7 and the random arms, in order."""
ROUND_HOME = [0.0, 0.6, 0.0, 1.2, 0.0, 0.8, 0.0]
"""round7's and gripper7's home pose: the arm leant forward, the tip pointing down."""


def _file_spec(path):
    """The spec maker of a model file read as it is, without disabled self pairs."""
    return lambda: (mujoco.MjSpec.from_file(str(path)), set())


GRIPPER7 = ROUND7.with_name("gripper7.xml")
"""round7 with reference angles (``ref``) on three hinges and a two-finger gripper whose slide
joints, coupled by an equality constraint, the scenario holds still (``fixed_joints``)."""
GRIPPER7_HELD = ("finger_l", "finger_r")


def _gripper7_spec():
    """The file as it is, its held joints and their coupling deleted: the fingers then ride the
    hand where the file puts them, which is where MuJoCo's ``qpos0`` puts them."""
    spec = mujoco.MjSpec.from_file(str(GRIPPER7))
    for equality in list(spec.equalities):
        if {equality.name1, equality.name2} & set(GRIPPER7_HELD):
            spec.delete(equality)
    for name in GRIPPER7_HELD:
        spec.delete(spec.joint(name))
    return spec, set()


ARMS = {
    "kinova_gen3": {
        "spec": _gen3_spec,
        "joints": [f"Actuator{i}" for i in range(1, 8)],
        "flange": "right_hand",
        "home": [0.0, 0.65, 0.0, 1.89, 0.0, 0.6, -np.pi / 2],
    },
    "panda": {
        "spec": _panda_spec,
        "joints": [f"panda_joint{i}" for i in range(1, 8)],
        "flange": "panda_hand_tcp",
        "home": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
    },
    "round7": {
        "spec": _file_spec(ROUND7),
        "joints": ROUND_JOINTS,
        "flange": "flange",
        "home": ROUND_HOME,
        "robot": {"mjcf": str(ROUND7)},
    },
    "gripper7": {
        "spec": _gripper7_spec,
        "joints": ROUND_JOINTS,
        "flange": "hand",
        "home": ROUND_HOME,
        "robot": {"mjcf": str(GRIPPER7), "fixed_joints": list(GRIPPER7_HELD)},
    },
}
"""The audited arms; a scenario names one by ``robot`` (default ``{model: <its key>}``)."""


def random_arm_mjcf(rng, name):
    """A random 7-joint arm of round geoms, as a user's own MJCF might be: each link a capsule or
    a cylinder (a ball at a third of the joints) of random length and radius, its hinge about z
    or y tilted at random, a reference angle on about 40 % of them, a random small rotation of each
    body, limits of 1.5-2.8 rad; a cylinder base and an empty ``tip`` body as the flange. Returns
    the MJCF text and a home pose inside the limits."""
    bodies, z, home = [], 0.1, []
    for i in range(7):
        axis = np.array([0.0, 0.0, 1.0] if i % 2 == 0 else [0.0, 1.0, 0.0]) + rng.normal(0, 0.15, 3)
        length, radius = rng.uniform(0.08, 0.28), rng.uniform(0.025, 0.05) * (1 - 0.08 * i)
        ref = rng.uniform(-0.5, 0.5) if rng.random() < 0.4 else 0.0
        limit = rng.uniform(1.5, 2.8)
        quat = " ".join(f"{v:.4f}" for v in np.r_[1.0, rng.normal(0, 0.1, 3)])
        if rng.random() < 0.6:
            geom = f'<geom type="capsule" fromto="0 0 {radius:.4f} 0 0 {length:.4f}" size="{radius:.4f}"/>'
        else:
            geom = f'<geom type="cylinder" size="{radius:.4f} {length / 2:.4f}" pos="0 0 {length / 2 + radius:.4f}"/>'
        if rng.random() < 0.3:
            geom += f'<geom type="sphere" size="{1.2 * radius:.4f}"/>'
        bodies.append(
            f'<body name="l{i + 1}" pos="0 0 {z:.4f}" quat="{quat}"><joint name="j{i + 1}" '
            f'axis="{" ".join(f"{v:.3f}" for v in axis)}" range="{-limit:.3f} {limit:.3f}" ref="{ref:.3f}"/>{geom}'
        )
        z = length + radius + 0.02
        home.append(float(np.clip(rng.uniform(-0.6, 0.6) + 0.5 * (i % 2), 0.2 - limit, limit - 0.2)))
    text = (
        f'<mujoco model="{name}"><compiler angle="radian"/><worldbody><body name="base">'
        f'<geom type="cylinder" size="0.06 0.05" pos="0 0 0.05"/>{"".join(bodies)}'
        f'<body name="tip" pos="0 0 {z:.4f}"/>{"</body>" * 7}</body></worldbody></mujoco>'
    )
    return text, home


def add_random_arms(k, seed, folder):
    """Register ``k`` random arms (:func:`random_arm_mjcf`, seeded) in :data:`ARMS`, their files
    written into ``folder``; their names."""
    rng, names = np.random.default_rng([seed, 1000]), []
    folder.mkdir(parents=True, exist_ok=True)
    for a in range(k):
        name = f"random{a}"
        text, home = random_arm_mjcf(rng, name)
        path = (folder / f"{name}-seed{seed}.xml").resolve()
        path.write_text(text)
        ARMS[name] = {
            "spec": _file_spec(path),
            "joints": ROUND_JOINTS,
            "flange": "tip",
            "home": home,
            "robot": {"mjcf": str(path), "flange": "tip"},
        }
        names.append(name)
    return names


class Checker:
    """One robot among its obstacles in MuJoCo: the collision geoms from the model file, each
    obstacle on a mocap body (so that it can move), the tool as a capsule on the flange.

    Parameters
    ----------
    arm : str
        A key of :data:`ARMS`.
    obstacles : list of dict
        Scenario shapes (``type``: box | sphere | capsule | cylinder, optional ``velocity``).
    tool : sequence of 3 floats or None
        The tool point in the flange frame (m).
    """

    def __init__(self, arm, obstacles=(), tool=None):
        info = ARMS[arm]
        spec, disabled = info["spec"]()
        self.tool = None if tool is None else np.asarray(tool, float)
        if tool is not None:
            spec.body(info["flange"]).add_geom(
                name="tool",
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=[0, 0, 0, *tool],
                size=[TOOL_RADIUS, 0, 0],
            )
        self.obstacles = [dict(o) for o in obstacles]
        for i, ob in enumerate(self.obstacles):
            body = spec.worldbody.add_body(name=f"obstacle{i}", mocap=True)
            body.add_geom(name=f"obstacle{i}", **_geom(ob))
        self.m = spec.compile()
        self.d = mujoco.MjData(self.m)
        m = self.m
        self.flange = m.body(info["flange"]).id
        jid = [m.joint(n).id for n in info["joints"]]
        self.qadr = m.jnt_qposadr[jid]
        limited = m.jnt_limited[jid].astype(bool)
        self.lower = np.where(limited, m.jnt_range[jid, 0], -np.inf)
        self.upper = np.where(limited, m.jnt_range[jid, 1], np.inf)
        obstacle_bodies = {m.body(f"obstacle{i}").id for i in range(len(self.obstacles))}
        self.names = [m.geom(g).name or f"{m.body(m.geom_bodyid[g]).name}#{g}" for g in range(m.ngeom)]
        self.robot = [
            g
            for g in range(m.ngeom)
            if m.geom_bodyid[g] not in obstacle_bodies and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
        self.obstacle_geoms = [m.geom(f"obstacle{i}").id for i in range(len(self.obstacles))]
        link = [self._link(b) for b in range(m.nbody)]
        self_pairs = []
        for i, a in enumerate(self.robot):
            for b in self.robot[i + 1 :]:
                la, lb = link[m.geom_bodyid[a]], link[m.geom_bodyid[b]]
                adjacent = la == lb or link[m.body_parentid[la]] == lb or link[m.body_parentid[lb]] == la
                named = frozenset((m.body(m.geom_bodyid[a]).name, m.body(m.geom_bodyid[b]).name))
                if not adjacent and named not in disabled:
                    self_pairs.append((a, b))
        world_pairs = [(a, o) for a in self.robot for o in self.obstacle_geoms]
        self.pairs = np.array(world_pairs + self_pairs, dtype=int).reshape(-1, 2)
        self.is_self = np.r_[np.zeros(len(world_pairs), bool), np.ones(len(self_pairs), bool)]

    def _link(self, body):
        """The body that starts the rigid group ``body`` is in (joint-free bodies join their parent)."""
        m = self.m
        while m.body_jntnum[body] == 0 and m.body_parentid[body] != 0:
            body = m.body_parentid[body]
        return body

    def poses(self, t, q):
        """Geom positions (n, ngeom, 3) and orientations (n, ngeom, 9) at times t (n,), joints q (n, 7)."""
        m, d = self.m, self.d
        c0 = np.array([_centre(o) for o in self.obstacles]).reshape(-1, 3)
        v = np.array([o.get("velocity", [0, 0, 0]) for o in self.obstacles], float).reshape(-1, 3)
        X, R = np.empty((len(t), m.ngeom, 3)), np.empty((len(t), m.ngeom, 9))
        for k in range(len(t)):
            d.qpos[self.qadr] = q[k]
            d.mocap_pos[:] = c0 + v * t[k]
            mujoco.mj_kinematics(m, d)
            X[k], R[k] = d.geom_xpos, d.geom_xmat
        return X, R

    def tool_points(self, q, tool=None):
        """The tool point in the base frame (n, 3) at joints q (n, 7): the flange body's pose
        from MuJoCo's kinematics, times the tool offset (default: the checker's tool)."""
        m, d = self.m, self.d
        tool = self.tool if tool is None else np.asarray(tool, float)
        out = np.empty((len(q), 3))
        for k in range(len(q)):
            d.qpos[self.qadr] = q[k]
            mujoco.mj_kinematics(m, d)
            out[k] = d.xpos[self.flange] + d.xmat[self.flange].reshape(3, 3) @ tool
        return out

    def distances(self, t, q, pairs=None):
        """Smallest signed distance (m, capped at DISTMAX) of each pair at each sample: (n, pairs).
        Brute force, for placing obstacles on short sample sets."""
        pairs = self.pairs if pairs is None else pairs
        X, R = self.poses(t, q)
        out = np.empty((len(t), len(pairs)))
        for k in range(len(t)):
            self.d.geom_xpos[:], self.d.geom_xmat[:] = X[k], R[k]
            for p, (a, b) in enumerate(pairs):
                out[k, p] = mujoco.mj_geomDistance(self.m, self.d, a, b, 1.0, None)
        return out

    def replay(self, t, q):
        """Minimum distance of the obstacle pairs and of the self pairs over samples t (n,), q (n, 7).

        Each pair is re-evaluated only where it may be closer than the smallest distance of its
        kind found so far: between evaluations a geom's points move at most its origin's
        displacement plus its rotation angle times its bounding radius, so a skipped sample
        cannot hold a smaller distance, and the minima are those of evaluating every sample.
        """
        X, R = self.poses(t, q)
        moved = np.linalg.norm(np.diff(X, axis=0), axis=2) + self.m.geom_rbound * 2 * np.arcsin(
            np.minimum(np.linalg.norm(np.diff(R, axis=0), axis=2) / (2 * np.sqrt(2)), 1.0)
        )
        travel = np.vstack([np.zeros(self.m.ngeom), np.cumsum(moved, axis=0)])
        a, b = self.pairs.T
        last_d, last_k = np.full(len(a), -np.inf), np.zeros(len(a), int)
        best = {False: [DISTMAX, None], True: [DISTMAX, None]}
        for k in range(len(t)):
            bound = last_d - (travel[k, a] - travel[last_k, a]) - (travel[k, b] - travel[last_k, b])
            threshold = np.where(self.is_self, best[True][0], best[False][0])
            todo = np.flatnonzero(bound < threshold)
            if not todo.size:
                continue
            self.d.geom_xpos[:], self.d.geom_xmat[:] = X[k], R[k]
            for p in todo:
                dist = mujoco.mj_geomDistance(self.m, self.d, a[p], b[p], DISTMAX, None)
                last_d[p], last_k[p] = dist, k
                kind = best[bool(self.is_self[p])]
                if dist < kind[0]:
                    kind[0], kind[1] = dist, (float(t[k]), self.names[a[p]], self.names[b[p]])
        return {"obstacle": best[False], "self": best[True]}

    def limit_violation(self, q, margin=0.0):
        """Largest excess (rad) of q (n, 7) over the limits shrunk by ``margin`` (one or (7,))."""
        over = np.maximum(self.lower + margin - q, q - (self.upper - margin))
        return max(float(np.max(over)), 0.0)


def _centre(shape):
    if shape["type"] in ("capsule", "cylinder"):
        return 0.5 * (np.asarray(shape["a"], float) + np.asarray(shape["b"], float))
    return np.asarray(shape["center"], float)


def _outside(box, thickness=1.0):
    """Six boxes, one beyond each face of the scenario box ``box`` (dict), ``thickness`` thick and
    wider than the box by it on every side: a convex geom is inside the box exactly where it is
    clear of all six (for geoms within ``thickness`` of the box, as an arm's are), and its
    distance to the box's boundary is its least distance to them."""
    c, h = np.asarray(box["center"], float), np.asarray(box["half_extents"], float)
    out = []
    for axis in range(3):
        for side in (-1.0, 1.0):
            centre, half = c.copy(), h + thickness
            centre[axis] += side * (h[axis] + thickness)
            half[axis] = thickness
            out.append({"type": "box", "center": list(centre), "half_extents": list(half)})
    return out


def _tool_clearance(tool_set, points):
    """Least clearance (m) of the tool points (n, 3) over the scenario's ``tool_safe_set``
    (halfspaces ``normal . x <= offset`` and boxes to stay inside, spheres to avoid), each
    shape's exact distance, their plain minimum (no smoothing: it is larger than a smooth one)."""
    clearance = [np.inf]
    for shape in tool_set.get("stay_inside", []):
        if shape["type"] != "halfspace":
            raise NotImplementedError(shape["type"])
        n = np.asarray(shape["normal"], float)
        clearance.append(np.min((shape["offset"] - points @ n) / np.linalg.norm(n)))
    for shape in tool_set.get("avoid", []):
        if shape["type"] != "sphere":
            raise NotImplementedError(shape["type"])
        clearance.append(np.min(np.linalg.norm(points - shape["center"], axis=1) - shape["radius"]))
    return float(min(clearance))


def _geom(shape):
    """MjSpec geom fields of a scenario shape, relative to its (mocap) body at the shape's centre."""
    kind = shape["type"]
    if kind == "box":  # a rounded box lies inside the sharp one: checking the sharp one is stricter
        return {"type": mujoco.mjtGeom.mjGEOM_BOX, "size": shape["half_extents"]}
    if kind == "sphere":
        return {"type": mujoco.mjtGeom.mjGEOM_SPHERE, "size": [shape["radius"], 0, 0]}
    half = 0.5 * (np.asarray(shape["b"], float) - np.asarray(shape["a"], float))
    return {
        "type": mujoco.mjtGeom.mjGEOM_CAPSULE if kind == "capsule" else mujoco.mjtGeom.mjGEOM_CYLINDER,
        "fromto": [*(-half), *half],
        "size": [shape["radius"], 0, 0],
    }


# ---------------------------------------------------------------------------------- scenes
def demonstration(poses, duration, dt=0.01):
    """t (n,), q (n, 7): the curve through ``poses`` (2 or 3, (k, 7)) at equal path parameter,
    quadratic for 3, timed by minimum jerk so that it starts and ends at rest."""
    t = np.arange(0.0, duration + dt / 2, dt)
    u = t / duration
    p = u**3 * (10 - 15 * u + 6 * u**2)
    knots = np.linspace(0.0, 1.0, len(poses))
    basis = [  # Lagrange polynomials through the knots
        np.prod([(p - kj) / (ki - kj) for kj in knots if kj != ki], axis=0) for ki in knots
    ]
    return t, np.einsum("kn,kd->nd", np.array(basis), np.asarray(poses))


class Generator:
    """Random robot scenes, placed on the arm's meshes with MuJoCo."""

    def __init__(self, arm, rng):
        self.arm, self.rng = arm, rng
        self.bare = Checker(arm)
        lo, hi = self.bare.lower, self.bare.upper
        self.lo, self.hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)

    def pose(self, spread=0.9):
        home = np.asarray(ARMS[self.arm]["home"])
        q = home + self.rng.uniform(-spread, spread, 7)
        return np.clip(q, self.lo + 0.15, self.hi - 0.15)

    def motion(self, poses=None, inside=0.1, fold=False):
        """A demonstration through random poses, inside the limits by ``inside`` and clear of
        itself (by less than 2 cm somewhere if it is to ``fold``); None if none was found."""
        for _ in range(1 if poses is not None else 400 if fold else 200):
            spread = 1.3 if fold else 0.9
            ps = poses if poses is not None else [self.pose(spread) for _ in range(self.rng.integers(2, 4))]
            t, q = demonstration(ps, float(self.rng.uniform(1.5, 3.0)))
            if self.acceptable(t, q, inside, fold):
                return t, q
        return None

    def acceptable(self, t, q, inside=0.1, fold=False):
        """Whether the motion stays inside the limits by ``inside``, above the floor the base
        stands on, 1 cm clear of itself (or between 0 and 2 cm somewhere, if it is to ``fold``),
        and SELF_ENDS clear of itself at the start and goal."""
        if np.any(q < self.lo + inside) or np.any(q > self.hi - inside):
            return False
        k = np.r_[0 : len(t) : 5, len(t) - 1]
        X, _ = self.bare.poses(t[k], q[k])
        if X[:, self.bare.robot, 2].min() < 0.0:
            return False
        d = self.bare.distances(t[k], q[k])
        ends = min(d[0].min(), d[-1].min()) > SELF_ENDS
        return ends and (0.0 < d.min() < 0.02 if fold else d.min() > 0.01)

    def place(self, checker, t, q, k, geom, direction, target, shift):
        """The obstacle centre c = p + shift + s direction (p the geom's position at sample k)
        with its distance to the whole arm at sample k equal to ``target`` (bisection on s)."""
        X, _ = checker.poses(t[k : k + 1], q[k : k + 1])
        p = X[0, geom] + shift

        def gap(s):
            checker.obstacles[0] = _moved(checker.obstacles[0], p + s * direction)
            return self.arm_distance(checker, t[k : k + 1], q[k : k + 1]).min()

        lo, hi = 0.0, 0.05
        while gap(hi) < target:
            lo, hi = hi, hi * 1.6
            if hi > 2.0:
                return None
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) < target else (lo, mid)
        checker.obstacles[0] = _moved(checker.obstacles[0], p + hi * direction)
        return checker.obstacles[0]

    @staticmethod
    def arm_distance(checker, t, q):
        """(n,) distance from the arm to the checker's obstacles, at samples t (n,), q (n, 7)."""
        pairs = checker.pairs[~checker.is_self]
        return checker.distances(t, q, pairs).min(axis=1)

    def obstacle(
        self, shape, t, q, tool=None, k=None, target=None, clear=(True, True), moving=False, late=0.0
    ):
        """``shape`` (with a placeholder centre) placed near a moving link of the arm at sample k
        (random in the middle of the motion), ``target`` (m) from the arm there; None when the
        start or goal pose (those flagged in ``clear``) is within CLEAR_ENDS of it. A ``moving``
        one crosses that place ``late`` seconds after the arm was there."""
        rng = self.rng
        for _ in range(20):
            checker = Checker(self.arm, [shape], tool)
            moving_geoms = [g for g in checker.robot if checker._link(checker.m.geom_bodyid[g]) > 2]
            if tool is not None:
                moving_geoms = [checker.m.geom("tool").id]
            kk = int(rng.uniform(0.25, 0.75) * len(t)) if k is None else k
            geom = int(rng.choice(moving_geoms))
            table = shape["type"] == "box" and shape["half_extents"][2] < 0.1 < max(shape["half_extents"])
            if table:  # under the lowest of the last three links in the middle of the motion
                links = sorted({checker._link(checker.m.geom_bodyid[g]) for g in moving_geoms})[-3:]
                moving_geoms = [g for g in moving_geoms if checker._link(checker.m.geom_bodyid[g]) in links]
                middle = np.arange(len(t) // 4, 3 * len(t) // 4, 5)
                X, _ = checker.poses(t[middle], q[middle])
                low, geom = np.unravel_index(
                    np.argmin(X[:, moving_geoms, 2]), (len(middle), len(moving_geoms))
                )
                kk, geom = int(middle[low]), int(moving_geoms[geom])
            X, _ = checker.poses(t[kk : kk + 1], q[kk : kk + 1])
            radial = np.array([*X[0, geom, :2], 0.0])
            radial /= max(np.linalg.norm(radial), 1e-9)
            if shape["type"] == "box" and max(shape["half_extents"]) > 0.2:  # a wall or a table
                axis = 2 if table else int(np.argmax(np.abs(radial[:2])))
                direction = np.zeros(3)
                direction[axis] = -1.0 if axis == 2 else np.sign(radial[axis])
                if not table:  # the wall's thin side along its normal
                    thin, wide, high = shape["half_extents"]
                    sides = [thin, wide, high] if axis == 0 else [wide, thin, high]
                    checker = Checker(self.arm, [dict(shape, half_extents=sides)], tool)
            else:
                direction = radial + rng.normal(0.0, 0.6, 3)
                direction /= np.linalg.norm(direction)
            goal = rng.uniform(-0.03, 0.02) if target is None else target
            # a table reaches 8 cm in, towards the base, from under the link: the rest is further out
            shift = radial * (max(shape["half_extents"][:2]) - 0.08) if table else np.zeros(3)
            placed = self.place(checker, t, q, kk, geom, direction, goal, shift)
            if placed is None:
                continue
            if moving:
                v = np.cross(direction, rng.normal(size=3))
                v *= rng.uniform(0.05, 0.4) / np.linalg.norm(v)
                placed = _moved(placed, _centre(placed) - v * (t[kk] + late))
                placed["velocity"] = [float(x) for x in v]
            check = Checker(self.arm, [placed], tool)
            ends = []
            if clear[0]:
                ends.append((t[:1], q[:1]))
            if clear[1]:  # the goal pose while the obstacle goes on moving
                tail = np.arange(t[-1], t[-1] + (30.0 if moving else 0.01), 0.05)
                ends.append((tail, np.repeat(q[-1:], len(tail), axis=0)))
            if all(self.arm_distance(check, tt, qq).min() > CLEAR_ENDS for tt, qq in ends):
                return placed
        return None

    def scene(self, kind):
        """(scenario dict without the demonstration, the demonstration t (n,), q (n, 7)), or None
        if placing failed. Obstacles are placed on the nominal motion, which differs from the
        demonstration where the scenario gives a new goal or ``tau``."""
        rng, u = self.rng, self.rng.uniform
        robot = {**ARMS[self.arm].get("robot", {"model": self.arm}), "joint_margin": 0.05}
        spec = {
            "robot": robot,
            "safe_set": {"blend": float(u(0.0, 0.01)), "margin": float(u(0.002, 0.01))},
            "zbf": {"gamma": float(u(5.0, 20.0))},
        }
        if kind == "limit":
            return self.limit_scene(spec)
        motion = self.motion(fold=kind == "fold")
        if motion is None:
            return None
        demo = t, q = motion
        if kind in VALID and rng.random() < 0.3:  # a new goal: the nominal motion generalises to it
            goal = q[-1] + u(-0.25, 0.25, 7)
            p = t / t[-1]
            shifted = q + np.outer(p**3 * (10 - 15 * p + 6 * p**2), goal - q[-1])
            if self.acceptable(t, shifted, fold=kind == "fold"):
                spec["goal"], q = [float(x) for x in goal], shifted
        if kind in VALID and rng.random() < 0.25:  # faster than taught
            spec["tau"] = float(t[-1] * u(0.7, 1.0))
            t = t * spec["tau"] / t[-1]
        tool = None
        shapes = []

        def ball():
            return {"type": "sphere", "center": [0, 0, 0], "radius": float(u(0.03, 0.1))}

        def box():
            return {"type": "box", "center": [0, 0, 0], "half_extents": [float(x) for x in u(0.02, 0.08, 3)]}

        if kind == "cartesian":  # the tool point's path, from the start pose to the goal pose
            # (which the IK's last pose need not be: obstacles keep clear of these two)
            spec["start"] = [float(x) for x in q[0]]
            spec.setdefault("goal", [float(x) for x in q[-1]])
            spec["demonstration"] = {"space": "cartesian"}
            demo = demo[0], self.bare.tool_points(demo[1], np.zeros(3))
        if kind in ("box", "sphere", "tool", "moving", "cartesian"):
            pick = {"box": box, "sphere": ball}.get(kind, rng.choice([box, ball]))
            if kind == "tool":
                tool = [0.0, 0.0, float(u(0.05, 0.25))]
                robot["tool"] = tool
                ends = Checker(self.arm, [], tool).distances(t[[0, -1]], q[[0, -1]])
                if ends.min() < SELF_ENDS:  # the tool, too, clear of the arm at the start and goal
                    return None
            shapes = [self.obstacle(pick(), t, q, tool, moving=kind == "moving")]
        elif kind == "capsule":
            axis = rng.normal(size=3)
            half = axis / np.linalg.norm(axis) * u(0.05, 0.2)
            rod = str(rng.choice(["capsule", "cylinder"]))
            shapes = [
                self.obstacle(
                    {"type": rod, "a": [*(-half)], "b": [*half], "radius": float(u(0.005, 0.05))}, t, q
                )
            ]
        elif kind == "wall":
            thin = [float(u(0.005, 0.02)), float(u(0.2, 0.5)), float(u(0.2, 0.4))]
            shapes = [self.obstacle({"type": "box", "center": [0, 0, 0], "half_extents": thin}, t, q)]
        elif kind == "table":
            slab = [float(u(0.25, 0.5)), float(u(0.25, 0.5)), float(u(0.02, 0.05))]
            shapes = [self.obstacle({"type": "box", "center": [0, 0, 0], "half_extents": slab}, t, q)]
        elif kind == "two":
            shapes = [self.obstacle(rng.choice([box, ball])(), t, q) for _ in range(2)]
        elif kind == "start collides":
            shapes = [self.obstacle(ball(), t, q, k=0, target=-0.02, clear=(False, True))]
        elif kind == "start outside":
            j = int(np.flatnonzero(np.isfinite(self.bare.upper))[rng.integers(0, 3)])
            start = q[0].copy()
            start[j] = self.bare.upper[j] + u(0.02, 0.2)
            spec["start"] = [float(x) for x in start]
        elif kind == "moving late":  # a ball crossing the goal pose after the motion has ended
            late = float(u(0.5, 5.0))
            target = float(u(-0.03, 0.03))
            shapes = [
                self.obstacle(
                    ball(), t, q, k=len(t) - 1, target=target, clear=(True, False), moving=True, late=late
                )
            ]
        elif kind == "goal covered":
            shapes = [self.obstacle(ball(), t, q, k=len(t) - 1, target=-0.03, clear=(True, False))]
        elif kind == "workspace":
            inside = self.workspace(t, q)
            if inside is None:
                return None
            spec["safe_set"]["stay_inside"] = [_plain(inside)]
        elif kind == "pen":
            tool = [0.0, 0.0, float(u(0.05, 0.2))]
            if Checker(self.arm, [], tool).distances(t[[0, -1]], q[[0, -1]]).min() < SELF_ENDS:
                return None
            inset = spec["safe_set"]["margin"] + spec["safe_set"]["blend"]
            robot["tool"], robot["tool_safe_set"] = tool, _plain(self.pen(t, q, tool, inset))
        if any(s is None for s in shapes):
            return None
        if shapes:
            spec["safe_set"]["avoid"] = [_plain(s) for s in shapes]
        return (spec, *demo)

    def workspace(self, t, q):
        """A box for the whole arm to stay inside (dict), whose face along a random direction (up,
        or out along x or y) cuts the nominal motion's meshes by up to 4 cm where they reach
        furthest that way (or misses them by up to 1 cm), CLEAR_ENDS clear of the start and goal
        poses; None if that face leaves them less room. The other faces are 2 m beyond the
        arm."""
        rng = self.rng
        axis, side = [(2, 1.0), (0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)][rng.integers(0, 5)]
        e = np.zeros(3)
        e[axis] = side
        half = np.full(3, 2.5)
        half[axis] = 0.5
        checker = Checker(self.arm, [{"type": "box", "center": [0, 0, 0], "half_extents": list(half)}])
        k = np.r_[0 : len(t) : 5, len(t) - 1]
        X, _ = checker.poses(t[k], q[k])
        reach = X[:, checker.robot] @ e + checker.m.geom_rbound[checker.robot]  # (samples, geoms)
        sample, geom = np.unravel_index(np.argmax(reach), reach.shape)
        beyond = self.place(
            checker, t, q, int(k[sample]), int(checker.robot[geom]), e, rng.uniform(-0.04, 0.01), 0
        )
        if beyond is None:
            return None
        ends = self.arm_distance(checker, t[[0, -1]], q[[0, -1]])
        if ends.min() <= CLEAR_ENDS:
            return None
        face = np.asarray(beyond["center"]) @ e - 0.5
        centre = np.zeros(3)
        centre[axis] = side * (face - 1.5)
        extents = np.full(3, 2.0)
        extents[axis] = 1.5
        return {"type": "box", "center": list(centre), "half_extents": list(extents)}

    def pen(self, t, q, tool, inset=0.0):
        """A ``tool_safe_set`` (dict): the tool point kept between two parallel planes of random
        normal, 1-4 cm beyond its start and goal on either side, besides the margins and blends
        of the world's (``inset``) and its own, which the tool's term of ``h`` loses (since seed
        221: a start or goal 8.8 mm inside its plane was refused with a world margin of 9 mm),
        which the nominal path leaves (on one of 20 normals tried; else the last one); half of
        them also keep it off a ball that the nominal path goes through, clear of the start and
        goal by 3 cm."""
        rng, u = self.rng, self.rng.uniform
        P = Checker(self.arm, [], tool).tool_points(q)
        for _ in range(20):
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            s = P @ n
            lo, hi = min(s[0], s[-1]) - u(0.01, 0.04), max(s[0], s[-1]) + u(0.01, 0.04)
            if s.min() < lo - 0.005 or s.max() > hi + 0.005:
                break
        out = {
            "stay_inside": [
                {"type": "halfspace", "normal": list(n), "offset": float(hi)},
                {"type": "halfspace", "normal": list(-n), "offset": float(-lo)},
            ],
            "blend": float(u(0.0, 0.002)),
            "margin": float(u(0.0005, 0.003)),
        }
        inset += out["blend"] + out["margin"]
        out["stay_inside"][0]["offset"] += inset
        out["stay_inside"][1]["offset"] += inset
        if rng.random() < 0.5:
            k = int(u(0.3, 0.7) * len(t))
            centre = P[k] + rng.normal(0.0, 0.005, 3)
            room = min(np.linalg.norm(P[0] - centre), np.linalg.norm(P[-1] - centre)) - 0.03
            if room > 0.01:
                radius = float(min(u(0.01, 0.04), room))
                out["avoid"] = [{"type": "sphere", "center": list(centre), "radius": radius}]
        return out

    def limit_scene(self, spec):
        """A joint's limit tightened (``joint_margin``) between the start and goal values and the
        nominal motion's extreme value of that joint, which swings towards it in the middle."""
        rng, u = self.rng, self.rng.uniform
        lo, hi = self.bare.lower, self.bare.upper
        for _ in range(50):
            j = int(rng.choice(np.flatnonzero(np.isfinite(hi))))
            side = float(rng.choice([-1.0, 1.0]))
            edge = hi[j] if side > 0 else lo[j]
            poses = [self.pose() for _ in range(3)]
            poses[1][j] = edge - side * u(0.15, 0.4)
            for e in (0, 2):
                poses[e][j] = poses[1][j] - side * u(0.4, 0.9)
            if not all(lo[j] + 0.15 <= p[j] <= hi[j] - 0.15 for p in poses):
                continue
            motion = self.motion(poses)
            if motion is None:
                continue
            t, q = motion
            extreme, ends = np.max(side * q[:, j]), max(side * q[0, j], side * q[-1, j])
            margin = side * edge - 0.5 * (extreme + ends)
            # the opposite limit, tightened by the same margin, must stay clear of the motion
            room = q[:, j].min() - (lo[j] + margin) if side > 0 else hi[j] - margin - q[:, j].max()
            if margin <= 0.05 or room < 0.05:
                continue
            margins = np.full(7, 0.05)
            margins[j] = margin
            spec["robot"]["joint_margin"] = [float(x) for x in margins]
            return spec, t, q
        return None


def _moved(shape, centre):
    """``shape`` (dict) with its centre at ``centre`` (3,)."""
    out = dict(shape)
    if shape["type"] in ("capsule", "cylinder"):
        shift = np.asarray(centre) - _centre(shape)
        out["a"], out["b"] = (list(np.asarray(shape[e], float) + shift) for e in ("a", "b"))
    else:
        out["center"] = list(np.asarray(centre, float))
    return out


def _plain(value):
    """Numpy scalars and arrays as plain Python numbers and lists, for YAML."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    return float(value) if isinstance(value, (float, np.floating, np.integer)) else value


# ---------------------------------------------------------------------------------- solving
def solve(path, method_args):
    """Run ``cdmp solve`` on ``path`` in a new process: (exit code, stderr, wall s, result or None,
    the exported (t (n,), q (n, 7)) or None)."""
    tag = method_args[1]
    out, csv = path.with_name(f"{path.stem}.{tag}.json"), path.with_name(f"{path.stem}.{tag}.csv")
    command = [sys.executable, "-m", "cdmp.cli", "solve", str(path), "--out", str(out)]
    command += ["--export-csv", str(csv), *method_args]
    start = time.perf_counter()
    run = subprocess.run(command, capture_output=True, text=True, check=False, timeout=600)
    wall = time.perf_counter() - start
    result = json.loads(out.read_text()) if run.returncode in (0, 1) and out.exists() else None
    motion = None
    if csv.exists():
        data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
        motion = data[:, 0], data[:, 1:8]
    return run.returncode, run.stderr, wall, result, motion, " ".join(command)


def audit(arm, path, motion):
    """The independent check of an exported motion against the scenario file ``path``."""
    spec = yaml.safe_load(path.read_text())
    robot, world = spec["robot"], spec["safe_set"]
    inside = world.get("stay_inside", [])
    if any(s["type"] != "box" or "velocity" in s for s in inside):
        raise NotImplementedError("a workspace other than a box at rest")
    obstacles = world.get("avoid", []) + [b for box in inside for b in _outside(box)]
    checker = Checker(arm, obstacles, robot.get("tool"))
    t, q = motion
    if any("velocity" in s for s in checker.obstacles):  # the arm rests at its goal; they go on
        tail = np.arange(t[-1] + 0.01, t[-1] + TAIL, 0.01)
        t, q = np.r_[t, tail], np.vstack([q, np.repeat(q[-1:], len(tail), axis=0)])
    found = checker.replay(t, q)
    margin = np.asarray(robot.get("joint_margin") or 0.0, float)
    tool_set = robot.get("tool_safe_set")
    # the tool point's clearance beyond its safe set's margin, which the certificate claims
    tool = (
        None if tool_set is None else _tool_clearance(tool_set, checker.tool_points(q)) - tool_set["margin"]
    )
    return {
        "obstacle": found["obstacle"][0],
        "self": found["self"][0],
        "where": min(found.values(), key=lambda f: f[0])[1],
        "limit": checker.limit_violation(q),
        "tightened limit": checker.limit_violation(q, margin),
        "tool": tool,
    }


def false_certificate(check):
    """Whether the independent ``check`` (:func:`audit`) of a certified motion contradicts it: a
    penetration of the real meshes (an obstacle, the outside of a workspace, the arm itself), a
    joint beyond its limit or its tightened limit (1e-9 rad), or the tool point closer to the
    boundary of its safe set than that set's margin (1 um: the exported samples are integrated
    again at the control rate)."""
    return (
        min(check["obstacle"], check["self"]) < 0
        or check["limit"] > 1e-9
        or check["tightened limit"] > 1e-9
        or (check["tool"] is not None and check["tool"] < -1e-6)
    )


def record(title, path, lines):
    """Append a finding to FINDINGS.md, the scene and its demonstration kept beside it."""
    keep = findings[0] / f"{path.parent.name}-{path.stem}"
    keep.mkdir(parents=True, exist_ok=True)
    for f in path.parent.glob(f"{path.stem}*"):
        shutil.copy(f, keep / f.name)
    with open(findings[0] / "FINDINGS.md", "a") as out:
        out.write(f"\n## {title}\n\nscene: `{keep / path.name}`\n\n" + "\n".join(lines) + "\n")
    print(f"FINDING: {title} ({keep / path.name})", file=sys.stderr)


def run_scene(arm, kind, path, method_args):
    """Solve one scene, check it independently, record what is wrong; the row for the report."""
    code, stderr, wall, result, motion, command = solve(path, method_args)
    row = {"arm": arm, "kind": kind, "name": path.stem, "path": path, "method": method_args[1], "code": code}
    row["wall"] = wall
    said = [f"command: `{command}`", f"exit {code}, stderr:", "```", stderr.strip(), "```"]
    if code not in (0, 1, 2) or "Traceback" in stderr or len(stderr.strip().splitlines()) > 2:
        record(f"{arm} {kind}: exit {code} / traceback", path, said)
    if code == 2 and kind in VALID:
        record(f"{arm} {kind}: a valid scene refused", path, said)
    if code == 2 and len(stderr.strip().splitlines()) != 1:
        record(f"{arm} {kind}: exit 2 without exactly one line", path, said)
    if kind in REFUSED and code != 2:
        record(f"{arm} {kind}: not refused (exit {code})", path, said)
    if result is None:
        return row
    cert = result["certificate"]
    row.update(
        status=result["status"],
        certified=bool(result["certified"]),
        total=result["timing"]["total_s"],
        min_h=cert.get("min_h"),
        lower_bound=cert.get("lower_bound"),
        cdmp_check=result.get("mujoco_check", {}),
    )
    theirs = row["cdmp_check"]
    if not row["certified"]:
        if row["status"] == "unsafe" and "mujoco" in result["message"].lower():
            record(f"{arm} {kind}: certificate withdrawn by cdmp's MuJoCo check", path, said + [str(theirs)])
        return row
    mine = row["check"] = audit(arm, path, motion)
    numbers = said + [f"independent checker: {mine}", f"cdmp mujoco_check: {row['cdmp_check']}"]
    if false_certificate(mine):
        record(f"{arm} {kind}: FALSE CERTIFICATE", path, numbers)
    if kind in REFUSED or kind == "goal covered":
        record(f"{arm} {kind}: certified although it should not be", path, numbers)
    if theirs.get("ran") and "min_distance" in theirs:
        mine_min = min(mine["obstacle"], mine["self"])
        if abs(min(theirs["min_distance"], DISTMAX) - mine_min) > 1e-4:
            record(f"{arm} {kind}: cdmp's mujoco_check disagrees with the independent one", path, numbers)
    return row


# ---------------------------------------------------------------------------------- report
def spread(values, worst=max):
    """'median / 90th percentile / worst' of ``values``."""
    if not values:
        return "n/a"
    tail = 10 if worst is min else 90
    return f"{np.median(values):.3f} / {np.percentile(values, tail):.3f} / {worst(values):.3f}"


def report(rows):
    for method in sorted({r["method"] for r in rows}):
        sel = [r for r in rows if r["method"] == method]
        print(f"\n### cdmp solve --method {method}\n")
        print("| robot | scenes | certified | not certified (exit 1) | refused (exit 2) | crashed (exit 3) |")
        print("|---|---|---|---|---|---|")
        for arm in sorted({r["arm"] for r in sel}, key=list(ARMS).index):
            mine = [r for r in sel if r["arm"] == arm]
            count = [sum(r["code"] == c for r in mine) for c in (1, 2, 3)]
            certified = sum(r.get("certified", False) for r in mine)
            print(f"| {arm} | {len(mine)} | {certified} | {count[0]} | {count[1]} | {count[2]} |")
        print("\n| kind | scenes | certified | not certified | refused |")
        print("|---|---|---|---|---|")
        for kind in KINDS:
            mine = [r for r in sel if r["kind"] == kind]
            if mine:
                print(
                    f"| {kind} | {len(mine)} | {sum(r.get('certified', False) for r in mine)} | "
                    f"{sum(r['code'] == 1 for r in mine)} | {sum(r['code'] == 2 for r in mine)} |"
                )
        certified = [r for r in sel if r.get("certified")]
        print(
            "\n| certified scene | kind | min h (proved >=) | real meshes: obstacles / self (m) | closest "
            "| joint limit / tightened (rad) | tool beyond its margin (m) | cdmp's check (m) | total s | wall s |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in certified:
            c = r["check"]
            where = (
                "-" if c["where"] is None else f"{c['where'][1]} / {c['where'][2]} at {c['where'][0]:.2f} s"
            )
            print(
                f"| {r['arm']} {r['name']} | {r['kind']} | {r['min_h']:.4f} ({r['lower_bound']:.4f}) | "
                f"{c['obstacle']:.4f} / {c['self']:.4f} | {where} | {c['limit']:.1e} / {c['tightened limit']:.1e} | "
                f"{'-' if c['tool'] is None else format(c['tool'], '.4f')} | "
                f"{r['cdmp_check'].get('min_distance', float('nan')):.4f} | {r['total']:.2f} | {r['wall']:.1f} |"
            )
        false = [r for r in certified if false_certificate(r["check"])]
        print(f"\nFALSE CERTIFICATES: {len(false)}" + "".join(f"\n  {r['kind']}: {r['path']}" for r in false))
        solved = [r for r in sel if "total" in r]
        clearance = [min(r["check"]["obstacle"], r["check"]["self"]) for r in certified]
        print("\n| median / 90th percentile / worst | all solved scenes | certified scenes |")
        print("|---|---|---|")
        print(
            f"| timing.total_s | {spread([r['total'] for r in solved])} | {spread([r['total'] for r in certified])} |"
        )
        print(
            f"| wall s (new process) | {spread([r['wall'] for r in sel])} | {spread([r['wall'] for r in certified])} |"
        )
        print(f"| clearance on the real meshes (m; 10th percentile, least) | | {spread(clearance, min)} |")


def write_scene(generator, kind, path, tries=10):
    """Place a scene of ``kind`` (:meth:`Generator.scene`, up to ``tries`` times) and write it to
    ``path`` (YAML), its demonstration beside it (``<stem>_joints.csv``, or ``<stem>_tool.csv`` for
    a tool-point path); ``path``, or None if none could be placed."""
    made = next(filter(None, (generator.scene(kind) for _ in range(tries))), None)
    if made is None:
        return None
    spec, t, q = made
    joints = q.shape[1] == 7  # else a tool-point path
    csv = path.with_name(f"{path.stem}_{'joints' if joints else 'tool'}.csv")
    header = "t," + (",".join(f"q{j}" for j in range(1, 8)) if joints else "x,y,z")
    np.savetxt(csv, np.column_stack([t, q]), delimiter=",", header=header, comments="", fmt="%.9f")
    demonstration = {**spec.get("demonstration", {}), "file": csv.name}
    path.write_text(
        f"# {generator.arm}, {kind}\n" + yaml.safe_dump(_plain(dict(spec, demonstration=demonstration)))
    )
    return path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20, help="scenes per robot (default 20)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("robot_suite"), help="folder kept with the scenes")
    parser.add_argument("--collocation", action="store_true", help="also --method collocation --points 50")
    parser.add_argument(
        "--findings", type=Path, default=FINDINGS, help=f"where findings go (default {FINDINGS})"
    )
    parser.add_argument(
        "--kinds", default=",".join(KINDS), help="the kinds generated in turn, by name, comma-separated"
    )
    parser.add_argument("--arms", default=",".join(ARMS), help="the arms audited, comma-separated")
    parser.add_argument(
        "--random-arms", type=int, default=0, help="also this many random arms of round geoms (seeded)"
    )
    args = parser.parse_args()
    kinds, arms = args.kinds.split(","), [a for a in args.arms.split(",") if a]  # --arms "": random ones only
    arms += add_random_arms(args.random_arms, args.seed, args.out / "models")
    for name, asked, known in (("kinds", kinds, KINDS), ("arms", arms, ARMS)):
        unknown = sorted(set(asked) - set(known))
        if unknown:
            parser.error(f"--{name}: unknown {', '.join(unknown)} (known: {', '.join(known)})")
    findings[0] = args.findings
    methods = [["--method", "exact"]] + (
        [["--method", "collocation", "--points", "50"]] if args.collocation else []
    )
    rows = []
    for a, arm in enumerate(ARMS):  # each arm's random stream by its place in ARMS, whichever are run
        if arm not in arms:
            continue
        folder = args.out / f"{arm}-seed{args.seed}"
        folder.mkdir(parents=True, exist_ok=True)
        generator = Generator(arm, np.random.default_rng([args.seed, a]))
        for i in range(args.n):
            kind = kinds[i % len(kinds)]
            path = write_scene(generator, kind, folder / f"{i:03d}.yaml")
            if path is None:
                print(f"{arm} {i:03d} {kind}: no scene could be placed", file=sys.stderr)
                continue
            for method in methods:
                row = run_scene(arm, kind, path, method)
                rows.append(row)
                print(
                    f"{arm} {row['name']} {kind:14s} {row['method']:11s} exit {row['code']} "
                    f"{row.get('status', '-'):13s} total {row.get('total', float('nan')):6.2f} s "
                    f"wall {row['wall']:5.1f} s"
                    + (
                        f" clearance {min(row['check']['obstacle'], row['check']['self']):.4f} m"
                        if "check" in row
                        else ""
                    ),
                    file=sys.stderr,
                )
    report(rows)


if __name__ == "__main__":
    main()
