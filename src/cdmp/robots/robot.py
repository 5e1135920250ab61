"""The robot as the planner sees it: joints, limits, a sphere cover and its forward kinematics.

Sphere ``i`` has centre ``p_i(q)`` and radius ``radii[i]`` and belongs to link ``sphere_link[i]``
(an index into ``link_names``; the tool, when there is one, is the last "link"). The tool is a
capsule of radius ``tool_radius`` from the flange's origin to the tool point ``tool`` (given in the
flange frame); balls of radius ``sqrt(2) tool_radius`` centred at most ``2 tool_radius`` apart on
its axis cover it (every point of the capsule is within ``tool_radius`` of the axis and within
``tool_radius`` along it of a centre).
"""

from __future__ import annotations

import functools
import importlib.util
import json
from importlib import resources
from pathlib import Path

import numpy as np

from cdmp import _cache
from cdmp.errors import FieldError
from cdmp.robots import cover as _cover
from cdmp.robots import model as _model
from cdmp.robots.kinematics import LinkPoints
from cdmp.shapes import NUMPY

COVER_MAX_EDGE = 0.01
"""Longest edge (m) of the hull triangles each of which must lie in one ball (cover.py)."""


def cover_file(name):
    """Path of a built-in model's stored cover (package data)."""
    return resources.files("cdmp.robots") / "data" / f"{name}_cover.json"


def link_vertices(m, chain):
    """The vertices of every link's collision geometry, in the link's frame: ``{link name: (k,
    3) array}``, in the order of the links' indices."""
    geoms = _model.collision_geoms(m)
    return {
        chain.names[link]: np.vstack([_model.geom_vertices(m, g) for g, k in geoms if k == link])
        for link in sorted({k for _, k in geoms})
    }


def link_covers(vertices, max_edge=COVER_MAX_EDGE):
    """Generate the cover of every link of :func:`link_vertices`: ``{link name: (centers,
    radii)}`` (centres in the link's frame)."""
    return {name: _cover.cover_hull(v, max_edge=max_edge) for name, v in vertices.items()}


def link_hulls(vertices):
    """The convex hull of each link's collision geometry (:func:`link_vertices`): ``{link name:
    trimesh.Trimesh}``."""
    return {name: _cover.hull_mesh(v) for name, v in vertices.items()}


def link_excess(hulls, covers):
    """Proved bound (m) of how far each link's cover reaches beyond the convex hull of its
    collision geometry (:func:`link_hulls`; :func:`cover.excess_bound`): ``{link name: excess}``."""
    return {
        link: float(_cover.excess_bound(hulls[link], centers, radii).max())
        for link, (centers, radii) in covers.items()
    }


def covers_contain(hulls, covers, max_edge=COVER_MAX_EDGE):
    """Whether ``covers`` (``{link name: (centers, radii)}``) meet the criterion of
    :mod:`cdmp.robots.cover` for the links' hulls (:func:`link_hulls`): the same links, and every
    triangle of each hull's subdivided surface inside one ball."""
    return list(covers) == list(hulls) and all(
        np.all(_cover.covering_ball(_cover.surface_triangles(hull, max_edge), *covers[n]) >= 0)
        for n, hull in hulls.items()
    )


def _joints_between(chain, a, b):
    """Number of joints on the tree path between links ``a`` and ``b``."""

    def up(k):
        path = []
        while k >= 0:
            path.append(k)
            k = int(chain.parent[k])
        return path

    pa, pb = up(a), up(b)
    common = set(pa) & set(pb)
    steps = [k for k in pa if k not in common] + [k for k in pb if k not in common]
    return sum(1 for k in steps if chain.joint[k] >= 0)


class Robot:
    """A serial arm ready for planning; build it with :func:`load_robot`.

    Attributes follow the interface agreed in the project (see the package docstring).
    """

    def __init__(
        self,
        name,
        model_file,
        chain,
        joint_names,
        limits,
        covers,
        flange,
        fixed_joints=(),
        disabled_pairs=(),
        max_velocity=None,
        max_acceleration=None,
        tool=None,
        tool_radius=0.01,
        cover_excess=None,
    ):
        self.name = name
        self.model_file = str(model_file)
        self.fixed_joints = tuple(fixed_joints)
        self.chain = chain
        self.joint_names = list(joint_names)
        self.lower, self.upper = np.array(limits[:, 0]), np.array(limits[:, 1])
        self.max_velocity = None if max_velocity is None else np.asarray(max_velocity, float)
        self.max_acceleration = None if max_acceleration is None else np.asarray(max_acceleration, float)
        if flange not in chain.names:
            raise FieldError(
                "flange",
                f"names no link of {Path(model_file).name}: {flange!r} (its links: {', '.join(chain.names)})",
            )
        self.flange = flange
        self.flange_index = chain.names.index(flange)
        self.tool = np.zeros(3) if tool is None else np.asarray(tool, float).reshape(3)
        self.tool_radius = float(tool_radius)
        self.cover_excess = dict(cover_excess or {})
        """Proved bound (m) of how far each link's cover reaches beyond its meshes, by link name,
        for the links whose cover data has it (:func:`link_excess`)."""

        cover_links = [n for n in chain.names if n in covers]
        frame, local, radii, owner = [], [], [], []
        for i, n in enumerate(cover_links):
            centers, r = covers[n]
            frame += [chain.names.index(n)] * len(r)
            local.append(np.asarray(centers, float).reshape(-1, 3))
            radii.append(np.asarray(r, float))
            owner += [i] * len(r)
        self.link_names = cover_links
        link_frames = [chain.names.index(n) for n in cover_links]
        if tool is not None:
            length = float(np.linalg.norm(self.tool))
            count = int(np.ceil(length / (2 * self.tool_radius))) + 1
            local.append(np.linspace(0, 1, count)[:, None] * self.tool[None, :])
            radii.append(np.full(count, np.sqrt(2) * self.tool_radius))
            frame += [self.flange_index] * count
            owner += [len(cover_links)] * count
            self.link_names = cover_links + ["tool"]
            link_frames.append(self.flange_index)
        self.sphere_frame = np.array(frame, int)
        self.sphere_local = np.vstack(local)
        self.radii = np.concatenate(radii)
        self.sphere_link = np.array(owner, int)

        disabled = {frozenset(p) for p in disabled_pairs}
        pairs = []
        for a in range(len(self.link_names)):
            for b in range(a + 1, len(self.link_names)):
                if _joints_between(chain, link_frames[a], link_frames[b]) <= 1:
                    continue  # rigidly joined or adjacent: always touching, never colliding
                if frozenset((self.link_names[a], self.link_names[b])) in disabled:
                    continue
                pairs.append((a, b))
        self.self_link_pairs = pairs
        """Link index pairs that may collide (into ``link_names``)."""
        idx = [np.flatnonzero(self.sphere_link == k) for k in range(len(self.link_names))]
        sp = [(i, j) for a, b in pairs for i in idx[a] for j in idx[b]]
        self.self_pairs = np.array(sp, int).reshape(-1, 2)

        self._cover = LinkPoints(self.sphere_frame, self.sphere_local)
        self._tool = LinkPoints([self.flange_index], [self.tool])
        self.center_speed_bound = chain.speed_bound(self.sphere_frame, self.sphere_local)
        self.tool_speed_bound = float(chain.speed_bound([self.flange_index], [self.tool])[0])
        self.pair_speed_bound = self._pair_speed_bound()
        """Bound of the Lipschitz constant in ``q`` (2-norm) of each self pair's distance
        ``|p_i(q) - p_j(q)|``, shape (p,) (:meth:`_pair_speed_bound`)."""

    def _pair_speed_bound(self):
        """``sqrt(L_i^2 + L_j^2)`` for each self pair ``(i, j)``, ``L_i`` the speed bound of ``p_i``
        in the frame of link ``c``, the deepest common ancestor of the two spheres' links
        (:meth:`Chain.speed_bound` with ``above``).

        Proof: ``T_c(q)`` is rigid and moves both spheres, so ``|p_i - p_j| = |x_i - x_j|`` with
        ``x_i`` the position of ``p_i`` in frame ``c``, which depends only on the joints ``A``
        between ``c`` and ``p_i``'s link, and ``x_j`` only on those, ``B``, between ``c`` and
        ``p_j``'s; ``A`` and ``B`` share no joint (``c`` is the deepest common link). Hence
        ``||p_i - p_j|(q) - |p_i - p_j|(q')| <= |x_i(q) - x_i(q')| + |x_j(q) - x_j(q')| <= L_i
        |q_A - q'_A| + L_j |q_B - q'_B| <= sqrt(L_i^2 + L_j^2) |q - q'|`` (Cauchy-Schwarz). On a
        serial arm ``c`` is the nearer link to the base, whose sphere is fixed in it (``L_i = 0``):
        only the joints between the two links count, instead of ``L_i + L_j`` from the base.
        """
        frame, chain = self.sphere_frame, self.chain
        if not len(self.self_pairs):
            return np.zeros(0)
        i, j = self.self_pairs[:, 0], self.self_pairs[:, 1]
        links = {
            (a, b): chain.common_ancestor(a, b) for a, b in set(zip(frame[i].tolist(), frame[j].tolist()))
        }
        c = np.array([links[a, b] for a, b in zip(frame[i].tolist(), frame[j].tolist())])
        # each sphere's bound below each ancestor once
        keys, back = np.unique(
            np.concatenate([np.stack([i, c], 1), np.stack([j, c], 1)]), axis=0, return_inverse=True
        )
        bound = chain.speed_bound(frame[keys[:, 0]], self.sphere_local[keys[:, 0]], above=keys[:, 1])
        L = bound[back.reshape(-1)].reshape(2, -1)
        return np.sqrt(L[0] ** 2 + L[1] ** 2)

    @property
    def n_joints(self):
        return len(self.joint_names)

    def centers(self, ns, q):
        """Sphere centres in the base frame.

        numpy: ``q`` (n, n_joints) -> (n, m, 3); casadi: ``q`` (n_joints, 1) -> (m, 3).
        """
        return self.chain.points(ns, _batch(ns, q), self.sphere_frame, self.sphere_local)

    def tool_point(self, ns, q):
        """Tool point in the base frame. numpy: (n, n_joints) -> (n, 3); casadi: -> (3, 1)."""
        p = self.chain.points(ns, _batch(ns, q), [self.flange_index], [self.tool])
        return p[:, 0, :] if ns is NUMPY else p.T

    def cover_and_tool(self, q):
        """Sphere centres and tool point from one forward kinematics (numpy), coordinates first.

        ``q`` (n, n_joints) -> centres (3, m, n) and tool point (3, n): the values of
        :meth:`centers` and :meth:`tool_point`, to the bit.
        """
        T = self.chain.frame_array(_batch(NUMPY, q))
        return self._cover.placed(T), self._tool.placed(T)[:, 0]

    def link_frames(self, q):
        """Poses of every chain link: ``R`` (n, n_links, 3, 3) and ``p`` (n, n_links, 3)."""
        T = self.chain.frame_array(_batch(NUMPY, q))
        R, p = T[:, :, :3].transpose(3, 0, 1, 2), T[:, :, 3].transpose(2, 0, 1)
        return np.ascontiguousarray(R), np.ascontiguousarray(p)


@functools.lru_cache(maxsize=8)
def _generated_covers(path, mtime, fixed_joints):
    """Covers of a model file without stored ones, and their :func:`link_excess`: made once per
    process and file version (``mtime`` is part of the key). Generating them takes seconds to
    minutes (the Panda's: 11 s), so they are kept in the cache on disk (:func:`cdmp._cache.cached`),
    by the links' collision geometry; a certificate rests on them, so the ones read from it are
    taken only where :func:`covers_contain` proves them again on this file's meshes (0.4 s for
    the Panda's), else generated again."""
    m, _ = _model.compile_model(path, fixed_joints)
    chain, _, _ = _model.chain_from_model(m, fixed_joints)
    vertices = link_vertices(m, chain)
    hulls = link_hulls(vertices)  # for the criterion and the excess alike
    names = list(vertices)
    key = repr((names, COVER_MAX_EDGE)).encode() + b"".join(v.tobytes() for v in vertices.values())

    def unpacked(rows):  # rows (spheres, 5): link index, centre, radius
        return {n: (rows[rows[:, 0] == i, 1:4], rows[rows[:, 0] == i, 4]) for i, n in enumerate(names)}

    def generate():
        covers = link_covers(vertices)
        return np.vstack(
            [np.column_stack([np.full(len(r), i), c, r]) for i, (c, r) in enumerate(covers.values())]
        )

    def valid(rows):
        return rows.ndim == 2 and rows.shape[1] == 5 and covers_contain(hulls, unpacked(rows))

    covers = unpacked(_cache.cached(key, generate, code=("robots/cover.py",), valid=valid))
    return covers, link_excess(hulls, covers)


def _stored_cover_name(path):
    """The built-in model whose file ``path`` is (its stored cover fits), else None."""
    for name, spec in _model.BUILTIN.items():
        try:
            same = Path(spec["file"]()).resolve() == Path(path).resolve()
        except ImportError:
            continue
        if same and cover_file(name).is_file():
            return name
    return None


def default_flange(chain):
    """The link a tool is mounted on when none is named: from the link the last joint moves,
    down its only child while there is one. The Panda's own URDF branches at ``panda_hand``
    (into its TCP frame and two fingers): the hand, not its last-listed finger."""
    moving = np.flatnonzero(np.asarray(chain.joint) >= 0)
    k = int(moving[np.argmax(np.asarray(chain.joint)[moving])])
    while len(children := np.flatnonzero(np.asarray(chain.parent) == k)) == 1:
        k = int(children[0])
    return chain.names[k]


def _batch(ns, q):
    return np.atleast_2d(np.asarray(q, float)) if ns is NUMPY else q


def load_robot(
    model, tool=None, tool_radius=0.01, lower=None, upper=None, flange=None, srdf=None, fixed_joints=None
):
    """Load a robot.

    Parameters
    ----------
    model : "kinova_gen3" | "panda" | path of a .urdf or MJCF .xml
    tool : array (3,), optional
        Tool point in the flange frame (m); adds the tool's cover (module docstring).
    lower, upper : array (n_joints,), optional
        Narrow the file's joint limits (radians); a value outside the file's range is refused.
    flange : str, optional
        Link whose frame carries the tool (default: a built-in's flange, else
        :func:`default_flange`).
    srdf : path, optional
        SRDF whose ``disable_collisions`` pairs are left out of the self-collision pairs.
    fixed_joints : list of str, optional
        Joints held still, each at its reference position (0 but for an MJCF ``ref``): every
        joint of the file that is not one of the arm's, such as a gripper's fingers.
    """
    # trimesh is only imported where a cover is generated (its import takes about a second), but a
    # missing extra is reported here, before anything else
    try:
        import mujoco  # noqa: F401
    except ImportError:
        raise ImportError(_model.INSTALL_HINT) from None
    if importlib.util.find_spec("trimesh") is None:
        raise ImportError(_model.INSTALL_HINT)
    spec = _model.BUILTIN.get(str(model))
    if spec is not None:
        name, path = str(model), spec["file"]()
        if not path.is_file():
            raise ImportError(_model.INSTALL_HINT)
        srdf = spec["srdf"]() if srdf is None and spec["srdf"] else srdf
        fixed = tuple(spec["fixed_joints"] if fixed_joints is None else fixed_joints)
        flange = spec["flange"] if flange is None else flange
    elif str(model).lower().endswith((".urdf", ".xml")):
        path, name, fixed = Path(model), Path(model).stem, tuple(fixed_joints or ())
    else:
        raise ValueError(f"robot model must be kinova_gen3, panda or a .urdf / .xml path, got {model!r}")
    m, _ = _model.compile_model(path, fixed)
    chain, joint_names, limits = _model.chain_from_model(m, fixed)
    _model.refuse_what_the_chain_ignores(m, path, fixed)
    for side, value in ((0, lower), (1, upper)):
        if value is not None:
            value = np.asarray(value, float).reshape(-1)
            field = ("lower", "upper")[side]
            if value.size != len(joint_names):
                raise FieldError(field, f"must have {len(joint_names)} values, got {value.size}")
            # an override may only narrow the model's range: wider, a certified motion could break the
            # limits the robot's own controller enforces
            wider = np.flatnonzero(value < limits[:, 0] if side == 0 else value > limits[:, 1])
            if wider.size:
                j = int(wider[0])
                raise FieldError(
                    f"{field}[{j}]",
                    f"= {value[j]:.6g} ({joint_names[j]}) is outside the model's range "
                    f"[{limits[j, 0]:.6g}, {limits[j, 1]:.6g}]; an override may only narrow it",
                )
            limits[:, side] = value
    empty = np.flatnonzero(limits[:, 0] >= limits[:, 1])
    if empty.size:
        j = int(empty[0])
        raise FieldError(
            f"lower[{j}]",
            f"= {limits[j, 0]:.6g} is not below the upper limit {limits[j, 1]:.6g} ({joint_names[j]})",
        )
    stored = _stored_cover_name(path)
    if stored is not None:
        data = json.loads(cover_file(stored).read_text())
        covers = {k: (np.array(v["centers"]), np.array(v["radii"])) for k, v in data["links"].items()}
        excess = {k: v["excess"] for k, v in data["links"].items() if "excess" in v}
    else:
        covers, excess = _generated_covers(str(Path(path).resolve()), Path(path).stat().st_mtime, fixed)
    disabled = _model.srdf_disabled_pairs(srdf) if srdf else ()
    # the makers' rates belong to the physical robot: also for its own file given by path, and for
    # the joints left when some are held, by name
    maker = spec or (_model.BUILTIN[stored] if stored is not None else None)
    rates = (None, None)
    if maker is not None and set(joint_names) <= set(maker["joints"]):
        index = [maker["joints"].index(n) for n in joint_names]
        rates = (maker["max_velocity"][index], maker["max_acceleration"][index])
    return Robot(
        name,
        path,
        chain,
        joint_names,
        limits,
        covers,
        default_flange(chain) if flange is None else flange,
        fixed,
        disabled,
        *rates,
        tool,
        tool_radius,
        excess,
    )
