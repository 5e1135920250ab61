"""Toy robot arms for the joint-space tests: serial chains of revolute joints with a few spheres
per link, with the attributes of :func:`cdmp.robots.load_robot`'s models (FK written once over
the array namespace, a proved bound on every sphere centre's speed).

Other test files import them directly (``from toy_robot import toy_arm``).
"""

import casadi as ca
import numpy as np

from cdmp.shapes import NUMPY


def _rotation(ns, axis, angle):
    """Rotation about the local ``axis`` ('y' or 'z') as 3 x 3 nested lists of entries."""
    c, s = (np.cos(angle), np.sin(angle)) if ns is NUMPY else (ca.cos(angle), ca.sin(angle))
    if axis == "z":
        return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    return [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]


def _apply(R, v):
    return [sum(R[i][k] * v[k] for k in range(3)) for i in range(3)]


def _compose(R, S):
    return [[sum(R[i][k] * S[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


class ToyArm:
    """A serial chain: joint ``j`` sits at ``offsets[j]`` in the frame of link ``j`` (link 0 is
    the base) and rotates link ``j + 1`` about its own ``axes[j]``.

    Parameters
    ----------
    offsets : list of (3,) arrays
    axes : list of {'y', 'z'}
    spheres : list of (link, local centre (3,), radius)
    tool : (link, local point (3,))
    self_pairs : list of (link, link)
        Links whose spheres may collide.
    lower, upper : array, shape (n_joints,)
    """

    def __init__(self, name, offsets, axes, spheres, tool, self_pairs, lower, upper):
        self.name = name
        self.offsets = [np.asarray(o, float) for o in offsets]
        self.axes = list(axes)
        self.joint_names = [f"joint{j + 1}" for j in range(len(axes))]
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.max_velocity = self.max_acceleration = None
        self.sphere_link = np.array([k for k, _, _ in spheres])
        self.local = np.array([c for _, c, _ in spheres], float)
        self.radii = np.array([r for _, _, r in spheres], float)
        self.tool = (tool[0], np.asarray(tool[1], float))
        links = set(map(frozenset, self_pairs))
        m = len(spheres)
        self.self_pairs = np.array(
            [
                (i, j)
                for i in range(m)
                for j in range(i + 1, m)
                if frozenset((self.sphere_link[i], self.sphere_link[j])) in links
            ],
            dtype=int,
        ).reshape(-1, 2)
        self.center_speed_bound = np.array(
            [self._speed_bound(k, c) for k, c in zip(self.sphere_link, self.local)]
        )
        self.tool_speed_bound = self._speed_bound(*self.tool)
        i, j = self.self_pairs.T
        self.pair_speed_bound = self.center_speed_bound[i] + self.center_speed_bound[j]
        self.model_file = None

    def _speed_bound(self, link, local):
        """``sqrt(sum_j r_j^2)`` over the joints before ``link``, ``r_j`` bounded by the chain's
        lengths from joint ``j`` to the point (triangle inequality): ``|dp/dq| <= it`` for all q."""
        r = [
            sum(np.linalg.norm(o) for o in self.offsets[j + 1 : link]) + np.linalg.norm(local)
            for j in range(link)
        ]
        return float(np.sqrt(np.sum(np.square(r))))

    def _frames(self, ns, q):
        """Origin and rotation of every link frame; entries (n,) (numpy, q (n, n_joints)) or
        scalars (CasADi, q (n_joints, 1))."""
        joints = [q[:, j] for j in range(q.shape[1])] if ns is NUMPY else [q[j] for j in range(q.shape[0])]
        R = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        o = [0.0, 0.0, 0.0]
        frames = [(o, R)]
        for offset, axis, qj in zip(self.offsets, self.axes, joints):
            o = [oi + di for oi, di in zip(o, _apply(R, offset))]
            R = _compose(R, _rotation(ns, axis, qj))
            frames.append((o, R))
        return frames

    def _points(self, ns, q, links, locals_):
        frames = self._frames(ns, q)
        points = []
        for k, c in zip(links, locals_):
            o, R = frames[k]
            points.append([oi + di for oi, di in zip(o, _apply(R, c))])
        if ns is NUMPY:
            n = q.shape[0]
            return np.stack(
                [np.stack([np.broadcast_to(x, (n,)) for x in p], axis=-1) for p in points], axis=1
            )
        return ca.vertcat(*[ca.horzcat(*p) for p in points])

    def centers(self, ns, q):
        """Sphere centres: numpy (n, n_joints) -> (n, m, 3); CasADi (n_joints, 1) -> (m, 3)."""
        return self._points(ns, q, self.sphere_link, self.local)

    def tool_point(self, ns, q):
        """Tool point: numpy (n, n_joints) -> (n, 3); CasADi -> (3, 1)."""
        p = self._points(ns, q, [self.tool[0]], [self.tool[1]])
        return p[:, 0, :] if ns is NUMPY else p.T

    def cover_and_tool(self, q):
        """Centres (3, m, n) and tool point (3, n), coordinates first (numpy)."""
        return self.centers(NUMPY, q).transpose(2, 1, 0), self.tool_point(NUMPY, q).T


def toy_arm():
    """Three joints (yaw at the base, then two pitches): a 0.3 m column, a 0.4 m upper arm and a
    0.3 m forearm. The forearm's spheres may touch the column's."""
    return ToyArm(
        "toy3",
        offsets=[[0, 0, 0], [0, 0, 0.3], [0.4, 0, 0]],
        axes=["z", "y", "y"],
        spheres=[
            (0, [0, 0, 0.1], 0.08),
            (0, [0, 0, 0.22], 0.08),
            (2, [0.1, 0, 0], 0.05),
            (2, [0.3, 0, 0], 0.05),
            (3, [0.1, 0, 0], 0.04),
            (3, [0.25, 0, 0], 0.04),
        ],
        tool=(3, [0.3, 0, 0]),
        self_pairs=[(0, 3)],
        lower=[-2.5, -2.0, -2.9],
        upper=[2.5, 2.0, 2.9],
    )


def toy_arm7():
    """Seven joints with alternating yaw and pitch axes, 1.1 m long, two spheres per moving link
    (a stand-in for a 7-DoF arm of the size of a Gen3)."""
    lengths = [0.15, 0.13, 0.2, 0.2, 0.2, 0.12, 0.1]
    spheres = [(0, [0, 0, 0.07], 0.07)]
    for k in range(1, 8):
        nxt = lengths[k] if k < 7 else 0.1
        spheres += [(k, [0, 0, 0.3 * nxt], 0.05), (k, [0, 0, 0.8 * nxt], 0.05)]
    return ToyArm(
        "toy7",
        offsets=[[0, 0, length] for length in lengths],
        axes=list("zyzyzyz"),
        spheres=spheres,
        tool=(7, [0, 0, 0.12]),
        self_pairs=[(i, j) for i in range(8) for j in range(i + 3, 8)],
        lower=np.full(7, -2.6),
        upper=np.full(7, 2.6),
    )
