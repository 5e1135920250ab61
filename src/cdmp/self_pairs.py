"""The self-collision terms of a joint safe set in numpy, evaluated only where they can matter.

A self pair ``(i, j)`` of spheres has the term ``|p_i(q) - p_j(q)| - r_i - r_j``
(:func:`pair_distance`, the one formula also used by CasADi). An arm has hundreds of such pairs
(735 on the Gen3, 1028 on the Panda) but, at any pose, few of them come near the smallest term of
``h``: :class:`SelfPairs` finds the others by two lower bounds and leaves them out.

- **Links.** Every sphere of link ``a`` lies in its link's ball: centre ``c_a(q)``, the centre of
  one of the link's spheres, radius ``R_a = max_i |p_i - c_a| + r_i`` over the link's spheres
  (constant: the link is rigid; measured at one pose). So for ``i`` on link ``a`` and ``j`` on link ``b``,
  ``|p_i - p_j| - r_i - r_j >= |c_a - c_b| - R_a - R_b`` (triangle inequality): one bound for all
  the sphere pairs of a link pair, at every pose.
- **Samples.** A pair's term is Lipschitz in ``q`` with the robot's ``pair_speed_bound``; taken exactly at every
  :data:`PAIR_STRIDE`-th sample (the anchors), it is bounded over the stretch to the next anchor by
  its constant times the farthest ``q`` gets from the anchor (module docstring of
  :mod:`cdmp.joint_safe_set`).
"""

from __future__ import annotations

import numpy as np

from .safe_set import running_min
from .shapes import NUMPY, norm

PAIR_STRIDE = 8
"""Samples from one exact evaluation of every self pair to the next in :meth:`SelfPairs.terms`."""
PAIR_DENSE = 0.25
"""Share of the self pairs' values needed above which :meth:`SelfPairs.terms` takes them all:
gathering each value needed costs more than gathering all of them in one go."""
PAIR_SLACK = 1e-9
"""Metres by which a self pair's bound must clear the fold besides ``2 blend``: more than the
rounding of forward kinematics (and of the links' balls), so that the fold is the plain one's to
the last bit even with ``blend = 0``."""


def pair_distance(ns, a, b, reach):
    """``|a - b| - reach``: the term of sphere pairs with centres ``a``, ``b`` (3 coordinates each)
    and radii summing to ``reach``."""
    return norm(ns, [ai - bi for ai, bi in zip(a, b)]) - reach


class SelfPairs:
    """The self pairs ``pairs`` (p, 2) of a robot's cover, for numpy.

    Parameters
    ----------
    pairs : int array, shape (p, 2)
        Sphere indices.
    radii : array, shape (m,)
    speed : array, shape (p,)
        The pairs' Lipschitz constants in ``q`` (``robot.pair_speed_bound``).
    sphere_link : int array, shape (m,)
        The link of every sphere.
    centers : array, shape (3, m)
        The sphere centres at any one pose (the links' balls are measured there).
    """

    def __init__(self, pairs, radii, speed, sphere_link, centers):
        self.pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        self.reach = radii[i] + radii[j]
        self.speed = np.asarray(speed, dtype=float)
        links, owner = np.unique(np.asarray(sphere_link, dtype=int), return_inverse=True)
        owner = owner.reshape(-1)
        # each link's ball about the centre of one of its spheres, the one giving the smallest ball
        self._middle, self._ball = np.zeros(links.size, dtype=int), np.zeros(links.size)
        for a in range(links.size):
            own = np.flatnonzero(owner == a)
            reach = np.linalg.norm(centers.T[own, None] - centers.T[None, own], axis=2) + radii[own, None]
            k = int(np.argmin(reach.max(axis=0)))
            self._middle[a], self._ball[a] = own[k], reach[:, k].max()
        groups, self._group = np.unique(np.stack([owner[i], owner[j]], axis=1), axis=0, return_inverse=True)
        self._group = self._group.reshape(-1)
        self._groups = groups.reshape(-1, 2)

    def _link_bound(self, xyz):
        """``|c_a - c_b| - R_a - R_b`` of every link pair (g, n), less :data:`PAIR_SLACK` for the
        rounding of the balls measured at one pose: below each of its pairs' terms."""
        a, b = self._groups[:, 0], self._groups[:, 1]
        i, j = self._middle[a], self._middle[b]
        reach = (self._ball[a] + self._ball[b] + PAIR_SLACK)[:, None]
        return pair_distance(NUMPY, [c[i] for c in xyz], [c[j] for c in xyz], reach)

    def values(self, xyz, rows=slice(None)):
        """The terms (k, n) of the pairs ``rows``, at every sample of the centres ``xyz`` (3 arrays
        (m, n))."""
        i, j = self.pairs[rows, 0], self.pairs[rows, 1]
        return pair_distance(NUMPY, [c[i] for c in xyz], [c[j] for c in xyz], self.reach[rows, None])

    def near(self, xyz, reach):
        """Indices of the pairs whose term is below ``reach`` at some sample; the minimum over the
        samples of each pair's term is only taken for the link pairs whose bound is below it."""
        live = ~(self._link_bound(xyz) >= reach).all(axis=1)  # NaN: live
        rows = np.flatnonzero(live[self._group])
        return rows[self.values(xyz, rows).min(axis=1, initial=np.inf) < reach] if rows.size else rows

    def closest(self, xyz, below=np.inf):
        """The pair whose term is smallest at some sample (the first of equal ones), if that
        term is below ``below``; else None. Only the pairs of the link pairs whose bound is at
        most the term of the pairs of the link pair with the smallest bound are evaluated."""
        bound = self._link_bound(xyz).min(axis=1)
        first = np.flatnonzero(self._group == np.argmin(bound))
        rows = np.flatnonzero(bound[self._group] <= min(below, self.values(xyz, first).min()))
        low = self.values(xyz, rows).min(axis=1, initial=np.inf)
        k = int(np.argmin(low)) if rows.size else 0
        return int(rows[k]) if rows.size and low[k] < below else None

    def terms(self, q, xyz, before, blend):
        """The self pairs' terms for :func:`~cdmp.safe_set.fold` after terms whose minimum is
        ``before`` (n,): the rows (k, n) of the pairs that can change the fold somewhere, in
        order, exact where they can and ``+inf`` where they provably cannot (so the fold skips
        them there, and the running minima it compares with stay above the fold: see
        :func:`~cdmp.safe_set.fold`).

        The fold before pair ``r`` is at most ``U_r``, the smallest of ``before`` and the upper
        bounds of the pairs before ``r``; where a lower bound of ``r`` is ``2 blend`` (plus
        :data:`PAIR_SLACK`) above it, the term leaves the fold unchanged. First the link pairs
        whose bound (module docstring) clears ``before`` at every sample are left out, then the
        pairs left are bounded over stretches of samples from their anchors. On a Gen3 reach 1%
        of the 735 pairs' values are needed.

        Parameters
        ----------
        q : array, shape (n, n_joints)
        xyz : list of 3 arrays, shape (m, n)
            The sphere centres at ``q``.
        before : array, shape (n,)
        blend : float
        """
        n, S, clear = len(q), PAIR_STRIDE, 2 * blend + PAIR_SLACK
        live = ~(self._link_bound(xyz) - before >= clear).all(axis=1)  # NaN: live
        rows = np.flatnonzero(live[self._group])
        if not rows.size:
            return np.zeros((0, n))
        anchors = np.arange(0, n, S)
        i, j = self.pairs[rows, 0], self.pairs[rows, 1]
        at_anchors = [c[:, anchors] for c in xyz]
        G = pair_distance(
            NUMPY, [a[i] for a in at_anchors], [a[j] for a in at_anchors], self.reach[rows, None]
        )
        step = np.linalg.norm(q - np.repeat(q[anchors], S, axis=0)[:n], axis=1)
        change = self.speed[rows, None] * np.maximum.reduceat(step, anchors)
        low, high = G - change, G + change
        U = np.empty_like(G)  # U[r]: the smallest of the stretch's largest ``before`` and high[:r]
        U[0] = np.maximum.reduceat(before, anchors)
        U[1:] = high[:-1]
        exact = ~(low - running_min(U) >= clear)  # NaN: exact
        if exact.mean() > PAIR_DENSE:
            return self.values(xyz, rows)
        needed = np.flatnonzero(exact.any(axis=1))
        T = np.full((needed.size, n), np.inf)
        at, stretch = np.nonzero(exact[needed])
        cols = (stretch[:, None] * S + np.arange(S)).ravel()
        at, cols = np.repeat(at, S)[cols < n], cols[cols < n]
        k = rows[needed[at]]
        i, j = self.pairs[k, 0], self.pairs[k, 1]
        T[at, cols] = pair_distance(
            NUMPY, [c[i, cols] for c in xyz], [c[j, cols] for c in xyz], self.reach[k]
        )
        return T
