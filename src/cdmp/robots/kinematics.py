"""Forward kinematics of a serial chain of revolute joints, written once over the array namespace.

Notation: link ``k`` has the pose ``T_k = (R_k, p_k)`` in the base frame; its *local* transform
relative to its parent, ``L_k(q_j)`` for the joint ``j`` that moves it (constant for a fixed link),
is exactly affine in ``(cos q_j, sin q_j)``::

    L_k(q) = M0 + M1 cos q + M2 sin q            (3 x 4 constant matrices)

because a rotation by ``q`` about the unit axis ``a`` is ``R(q) = a a^T + cos q (I - a a^T) +
sin q [a]_x`` (Rodrigues). ``T_k = T_parent(k) L_k`` then gives every frame. These two products
build CasADi expressions of one configuration (``q`` of shape (n_joints, 1)), as products with
sparse constant matrices so that constant zero factors are skipped, the graphs stay as small as a
hand-expanded formula and CasADi takes their derivatives exactly; and numpy arrays of ``n``
configurations (``q`` of shape (n, n_joints)), each product over whole arrays, since a Python step
per entry cost about 1 ms a call whatever ``n``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from cdmp.shapes import NUMPY


def skew(a):
    """Cross-product matrix ``[a]_x``, shape (3, 3), of a vector of shape (3,)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def local_coefficients(R, p, axis=None, point=None, zero=0.0):
    """Coefficients of ``L(q) = M0 + M1 cos q + M2 sin q`` for a link whose frame sits at ``(R, p)``
    in its parent's frame when ``q = zero`` and turns by ``q - zero`` about ``axis`` through
    ``point`` (both in its own frame); ``axis=None`` for a fixed link. ``zero`` is the joint's
    reference angle (MuJoCo's ``qpos0`` of a hinge, its MJCF ``ref``; 0 from a URDF).

    Returns
    -------
    array, shape (3, 3, 4)
        ``M0, M1, M2`` stacked; each is ``[rotation | translation]``.
    """
    M = np.zeros((3, 3, 4))
    M[0] = np.column_stack([R, p])
    if axis is None:
        return M
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    c = np.asarray(point, float)
    parts = [np.outer(a, a), np.eye(3) - np.outer(a, a), skew(a)]
    # x -> R(q) (x - c) + c, seen from the parent: R R(q) x + R (c - R(q) c) + p
    for i, P in enumerate(parts):
        M[i, :, :3] = R @ P
        M[i, :, 3] = -R @ P @ c
    M[0, :, 3] += R @ c + p
    # cos(q - z) = cos q cos z + sin q sin z and sin(q - z) = sin q cos z - cos q sin z
    cz, sz = np.cos(zero), np.sin(zero)
    M[1], M[2] = cz * M[1] - sz * M[2], sz * M[1] + cz * M[2]
    return M


@dataclass(frozen=True)
class Chain:
    """A tree of links in topological order (every parent before its children).

    Attributes
    ----------
    names : list of str, length n_links
    parent : array of int, shape (n_links,)
        Index of each link's parent, -1 for a link attached to the base frame.
    joint : array of int, shape (n_links,)
        Index of the joint that moves each link relative to its parent, -1 if fixed.
    local : array, shape (n_links, 3, 3, 4)
        ``M0, M1, M2`` of each link (:func:`local_coefficients`).
    joint_axis, joint_point : arrays, shape (n_joints, 3)
        Axis and a point of each joint, in the frame of the link it moves.
    """

    names: list
    parent: np.ndarray
    joint: np.ndarray
    local: np.ndarray
    joint_axis: np.ndarray
    joint_point: np.ndarray

    @property
    def n_joints(self):
        return len(self.joint_axis)

    def frames(self, ns, q):
        """Poses of every link in the base frame.

        Parameters
        ----------
        ns : Namespace
        q : array (n, n_joints) for NUMPY, SX/MX (n_joints, 1) for CASADI

        Returns
        -------
        list of (R, p), one per link
            numpy: ``R`` a 3 x 3 nested list and ``p`` a list of 3, each entry an (n,) array (views
            of :meth:`frame_array`); CasADi: ``R`` (3, 3) and ``p`` (3, 1) expressions.
        """
        if ns is NUMPY:
            return [(list(list(row) for row in T[:, :3]), list(T[:, 3])) for T in self.frame_array(q)]
        # products of SX matrices with sparse constants: CasADi makes one node per product of
        # structural nonzeros, so the graph is the entry-by-entry one with zero factors skipped,
        # at the cost of a few calls per link instead of one per entry (27 ms of a Gen3's cover)
        trig = {j: (ca.cos(q[j]), ca.sin(q[j])) for j in range(self.n_joints)}
        out = []
        for k in range(len(self.names)):
            M = [ca.sparsify(ca.DM(self.local[k, i])) for i in range(3)]
            if self.joint[k] < 0:
                L = ca.SX(M[0])
            else:
                c, s_ = trig[int(self.joint[k])]
                L = M[0] + M[1] * c + M[2] * s_
            if self.parent[k] < 0:
                out.append((L[:, :3], L[:, 3]))
                continue
            Rp, pp = out[self.parent[k]]
            out.append((ca.mtimes(Rp, L[:, :3]), ca.mtimes(Rp, L[:, 3]) + pp))
        return out

    def frame_array(self, q):
        """The poses of :meth:`frames` for numpy, as one array: the same ``L_k = M0 + M1 cos q_j +
        M2 sin q_j`` and ``T_k = T_parent(k) L_k``, each step for all links or all configurations
        in one product (the CasADi path's sparse products skip constant zeros; here a zero factor
        adds an exact zero, so the values agree to rounding).

        Parameters
        ----------
        q : array, shape (n, n_joints)

        Returns
        -------
        array, shape (n_links, 3, 4, n)
            ``[R | p]`` of every link, configurations last so that each entry is contiguous.
        """
        q = np.asarray(q, dtype=float)
        n, links = q.shape[0], len(self.names)
        # (1, cos q_j, sin q_j) of every joint; a fixed link reads the (1, 0, 0) appended last
        basis = np.empty((self.n_joints + 1, 3, n))
        basis[:, 0] = 1.0
        basis[:-1, 1], basis[:-1, 2] = np.cos(q.T), np.sin(q.T)
        basis[-1, 1:] = 0.0
        M = self.local.reshape(links, 3, 12).transpose(0, 2, 1)
        L = np.matmul(M, basis[self.joint]).reshape(links, 3, 4, n)
        T = np.empty_like(L)
        for k, up in enumerate(self.parent):
            if up < 0:
                T[k] = L[k]
                continue
            Rp = T[up, :, :3]
            T[k] = Rp[:, 0, None] * L[k, 0] + Rp[:, 1, None] * L[k, 1] + Rp[:, 2, None] * L[k, 2]
            T[k, :, 3] += T[up, :, 3]
        return T

    def points(self, ns, q, link, local_points):
        """Points fixed in links, in the base frame.

        Parameters
        ----------
        link : int array, shape (m,)
        local_points : array, shape (m, 3), each in its link's frame

        Returns
        -------
        numpy: array (n, m, 3); casadi: (m, 3) expression
        """
        if ns is NUMPY:
            return LinkPoints(link, local_points).placed(self.frame_array(q)).transpose(2, 1, 0)
        return LinkPoints(link, local_points).placed_casadi(self.frames(ns, q))

    def speed_bound(self, link, local_points, above=None):
        """Bound ``L_i >= ||d p_i / d q||_2`` over all ``q`` for points fixed in links; with
        ``above`` (link indices, one per point, each an ancestor of the point's link or the link
        itself), of the point's position in the frame of that link instead: the joints from the
        base to ``above`` move both rigidly, so only the joints between count.

        Column ``j`` of the Jacobian of a point ``p`` on a link moved by joints ``J`` (those on the
        path to the base) is ``a_j x (p - o_j)``, whose norm is the distance ``r_j`` of ``p`` to the
        axis of joint ``j``; so ``||dp/dq||_2 <= ||dp/dq||_F = sqrt(sum_j r_j^2)``. Walk from ``p``
        towards the base through the joints' points ``o_1, o_2, ...`` (nearest joint first). A
        joint's point lies on its axis, so it is fixed both in the link the joint moves and in that
        link's parent: ``p`` and ``o_1``, and each ``o_i`` and ``o_{i+1}``, are points of one
        rigid body, at distances that do not depend on ``q``, and so is the distance of ``o_i`` to
        the axis of joint ``i + 1``. The distance to an axis is 1-Lipschitz, hence for every ``q``
        ``r_{i+1} <= dist(o_i, axis_{i+1}) + |p - o_1| + |o_1 - o_2| + ... + |o_{i-1} - o_i|``
        (triangle inequality), and ``r_1`` is exactly the constant ``dist(p, axis_1)``. In the
        frame of the link ``above``, the same walk stops at it (its own joint moves it with the
        point).

        Returns
        -------
        array, shape (m,)
        """
        zero = np.zeros((1, self.n_joints))
        frames = self.frames(NUMPY, zero)
        pose = [
            (
                np.array([[np.asarray(v, float).ravel()[0] for v in row] for row in R]),
                np.array([np.asarray(v, float).ravel()[0] for v in p]),
            )
            for R, p in frames
        ]
        out = np.zeros(len(link))
        stop = np.full(len(link), -1) if above is None else np.asarray(above, dtype=int)
        for i, (k, x) in enumerate(zip(link, local_points)):
            R, p = pose[int(k)]
            here = R @ np.asarray(x, float) + p
            total, reach = 0.0, 0.0
            k = int(k)
            while k >= 0 and k != stop[i]:
                j = int(self.joint[k])
                if j >= 0:
                    Rk, pk = pose[k]
                    o = Rk @ self.joint_point[j] + pk
                    a = Rk @ self.joint_axis[j]
                    a = a / np.linalg.norm(a)
                    d = here - o
                    r = float(np.linalg.norm(d - (d @ a) * a)) + reach
                    total += r * r
                    reach += float(np.linalg.norm(d))
                    here = o
                k = int(self.parent[k])
            if k != stop[i]:
                raise ValueError(f"link {stop[i]} is not an ancestor of link {link[i]}")
            out[i] = np.sqrt(total)
        return out

    def common_ancestor(self, a, b):
        """The deepest link that is ``a`` or an ancestor of it and ``b`` or an ancestor of it;
        -1 (the base frame) if there is none (links of two trees, each attached to the base)."""
        up = set()
        while a >= 0:
            up.add(a)
            a = int(self.parent[a])
        while b >= 0 and b not in up:
            b = int(self.parent[b])
        return b


class LinkPoints:
    """Points fixed in links (``link`` (m,), ``local_points`` (m, 3) in their links' frames),
    grouped by link once, so that placing them (:meth:`placed`) is one product per link."""

    def __init__(self, link, local_points):
        link = np.asarray(link, dtype=int)
        X = np.asarray(local_points, dtype=float).reshape(-1, 3)
        self.size = len(link)
        self._X = np.column_stack([X, np.ones(len(X))])
        # not np.unique: its first call imports numpy.ma
        self._groups = [(k, np.flatnonzero(link == k)) for k in sorted(set(link.tolist()))]
        self._groups = [(k, on, self._X[on]) for k, on in self._groups]

    def placed(self, T):
        """The points in the base frame for the poses ``T`` (n_links, 3, 4, n) of
        :meth:`Chain.frame_array`: shape (3, m, n), each coordinate of every point contiguous."""
        # the same R x + p as [R | p] [x; 1], all points of a link in one product
        out = np.empty((3, self.size, T.shape[-1]))
        for k, on, X in self._groups:
            out[:, on] = X @ T[k]
        return out

    def placed_casadi(self, frames):
        """The points for the CasADi poses ``frames`` of :meth:`Chain.frames`: an (m, 3)
        expression, the same ``[R | p] [x; 1]`` per link, as a product with a sparse constant
        (its zero factors skipped)."""
        out = [None] * self.size
        for k, on, X in self._groups:
            R, p = frames[k]
            placed = ca.mtimes(ca.horzcat(R, p), ca.sparsify(ca.DM(X.T)))  # (3, len(on))
            for i, column in zip(on, ca.horzsplit(placed)):
                out[i] = column.T
        return ca.vertcat(*out)
