"""The safe set ``C(t) = {x : h(x, t) >= 0}`` composed from shapes.

``h(x, t) = smin(sdf_1, ..., sdf_m, -sdf'_1, ..., -sdf'_n; k) - margin`` where ``sdf_i`` are the
shapes to *avoid* (outside each is positive) and ``sdf'_j`` the shapes to *stay inside*; terms are
folded pairwise with the paper's smooth minimum

    smin(a, b, k) = min(a, b) - k/6 * (max(k - |a - b|, 0) / k)**3

which is a lower bound of ``min`` and at most ``k/6`` below it. Each term is 1-Lipschitz in ``x``
and ``smin`` is 1-Lipschitz in the max-norm of its arguments, so ``h`` is 1-Lipschitz in ``x``;
in ``t`` its Lipschitz constant is the fastest shape speed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import FieldError
from .shapes import CASADI, NUMPY


def smin(ns, a, b, k):
    """Smooth minimum (paper, eq. of the SDF union); ``k = 0`` gives ``min``."""
    if k == 0:
        return ns.fmin(a, b)
    return ns.fmin(a, b) - k / 6.0 * ns.cube(ns.fmax(k - ns.fabs(a - b), 0) / k)


SKIPPING_FOLD = 16
"""Terms from which :func:`fold` skips, in numpy, where a term cannot change it: with fewer (a
Cartesian safe set's few shapes) its bookkeeping costs more than it saves."""


SCAN_BLOCK = 8
"""Rows per block of :func:`running_min`'s scan."""
SCAN_WIDE = 256
"""Columns from which :func:`running_min` takes the rows one by one: each step's work then
outweighs its call, and the blocked scan's strided steps cost more than they save."""


def running_min(V):
    """``out[r] = min(V[0], ..., V[r])`` for ``V`` (p, k), NaN carried forward; every way
    below gives the same values (``min`` is exact). Narrow ``V``: the rows in blocks of
    :data:`SCAN_BLOCK`, each step of the scan for all blocks at once, then each block lowered by
    the minimum of the blocks before it, about ``SCAN_BLOCK + 2`` array steps instead of ``p``
    (numpy's ``minimum.accumulate`` on axis 0 is several times slower per entry than either)."""
    p, k = V.shape
    if k >= SCAN_WIDE:
        out = np.empty_like(V)
        out[0] = V[0]
        for r in range(1, p):
            np.minimum(out[r - 1], V[r], out=out[r])
        return out
    W = np.full((-(-p // SCAN_BLOCK) * SCAN_BLOCK, k), np.inf)
    W[:p] = V
    W = W.reshape(-1, SCAN_BLOCK, k)
    for o in range(1, SCAN_BLOCK):
        np.minimum(W[:, o - 1], W[:, o], out=W[:, o])
    if len(W) > 1:
        np.minimum(W[1:], np.minimum.accumulate(W[:-1, -1], axis=0)[:, None], out=W[1:])
    return W.reshape(-1, k)[:p]


def fold(ns, terms, k):
    """``smin(...smin(smin(T_0, T_1), T_2)..., T_last)`` with blend ``k``: CasADi over a list of
    scalars; numpy over the rows of ``T`` (n_terms, n), one value per column, equal to the plain
    fold to the last bit but skipping where a term cannot change it.

    A fold is at most the minimum of the terms folded so far (of any of them), and ``smin(f, T) =
    f`` exactly when ``T >= f + k`` (the cubic vanishes, ``fmin`` is ``f``). So a term is only
    folded in where it is below the running minimum of the terms before it plus ``2 k`` (twice
    ``k``, so that rounding cannot bring ``T - f`` below ``k``); a NaN is always folded in. An
    entry ``+inf`` stands for a term that cannot change the fold there: it is skipped, and the
    running minima, of the other terms, still bound the fold.
    """
    if ns is not NUMPY or len(terms) < SKIPPING_FOLD:
        h = terms[0]
        for v in terms[1:]:
            h = smin(ns, h, v, k)
        return h
    T = np.asarray(terms)
    h = T[0].copy()
    if len(T) == 1:
        return h
    before = running_min(T[:-1])
    matters = ~(T[1:] - before >= 2 * k)
    for i in np.flatnonzero(matters.any(axis=1)):
        cols = slice(None) if matters[i].all() else np.flatnonzero(matters[i])
        h[cols] = smin(ns, h[cols], T[i + 1, cols], k)
    return h


class SafeSet:
    """Safe set from shapes to avoid and shapes to stay inside.

    Parameters
    ----------
    avoid : list of Shape
        The motion stays outside each (outside their smooth union).
    stay_inside : list of Shape
        The motion stays inside each (inside their intersection).
    blend : float
        Smooth-minimum radius ``k`` (same length unit as the motion), ``>= 0``.
    margin : float
        Clearance kept from every boundary, ``>= 0``.
    """

    def __init__(self, avoid=(), stay_inside=(), blend=0.0, margin=0.0):
        self.avoid = list(avoid)
        self.stay_inside = list(stay_inside)
        if not self.avoid and not self.stay_inside:
            raise ValueError("a safe set needs at least one shape to avoid or stay inside")
        dims = {s.dim for s in self.avoid + self.stay_inside}
        if len(dims) != 1:
            raise ValueError(f"all shapes must have the same dimension, got {sorted(dims)}")
        self.dim = dims.pop()
        self.blend = float(blend)
        self.margin = float(margin)
        if not (np.isfinite(self.blend) and self.blend >= 0):
            raise FieldError("blend", f"must be >= 0, got {blend!r}")
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise FieldError("margin", f"must be >= 0, got {margin!r}")
        self._terms = [(s, 1.0) for s in self.avoid] + [(s, -1.0) for s in self.stay_inside]
        self._casadi = None

    def __repr__(self):
        return (
            f"SafeSet(avoid={self.avoid!r}, stay_inside={self.stay_inside!r}, "
            f"blend={self.blend!r}, margin={self.margin!r})"
        )

    def __eq__(self, other):
        """Equal safe sets have equal shapes in the same order, blend and margin."""
        if not isinstance(other, SafeSet):
            return NotImplemented
        return (self.avoid, self.stay_inside, self.blend, self.margin) == (
            other.avoid,
            other.stay_inside,
            other.blend,
            other.margin,
        )

    def __hash__(self):
        return hash((tuple(self.avoid), tuple(self.stay_inside), self.blend, self.margin))

    # ------------------------------------------------------------------ structure
    @property
    def shapes(self):
        """Every shape, avoided ones first."""
        return [s for s, _ in self._terms]

    lipschitz = 1.0
    """Proved Lipschitz constant of ``h`` in ``x`` (module docstring)."""

    @property
    def scale_lipschitz(self):
        """The Lipschitz constant a :class:`~cdmp.problem.Problem`'s scales of ``h`` are built on
        (``h_scale``, the default ``delta``): :attr:`lipschitz`."""
        return self.lipschitz

    @property
    def speed(self):
        """Lipschitz constant of ``h`` in ``t``: the fastest shape speed."""
        return max(s.speed for s in self.shapes)

    @property
    def is_time_varying(self):
        """True if any shape moves."""
        return self.speed > 0

    def structure(self):
        """A key that is equal for safe sets that differ only in shape parameters."""
        return (tuple((s.kind, len(s.params()), sign) for s, sign in self._terms), self.blend, self.margin)

    def params(self):
        """All shape parameters, concatenated; shape (n_params,)."""
        return np.concatenate([s.params() for s in self.shapes])

    def obstacle_size(self):
        """Radius of the bounding ball of the smallest bounded shape to avoid (how far a motion
        must move at least to let it pass), or ``None`` if there is none."""
        radii = [ball[1] for ball in (s.bounding_sphere() for s in self.avoid) if ball is not None]
        return min(radii) if radii else None

    # ------------------------------------------------------------------ the barrier function
    def _values(self, ns, x, t, p):
        """Each shape's term of ``h`` (its signed SDF), in the order of :attr:`shapes`, for the
        concatenated parameters ``p`` (n_params,)."""
        parts, offset = [], 0
        for shape in self.shapes:
            n = len(shape.params())
            parts.append(p[offset : offset + n])
            offset += n
        return self._signed(ns, x, t, parts)

    def _signed(self, ns, x, t, parts):
        """:meth:`_values` with each shape's own parameters ``parts`` (list of n_params_i)."""
        # ``1.0 * v`` is ``v``: an avoided term is not copied
        return [
            shape.sdf_at(ns, x, t, p) if sign > 0 else sign * shape.sdf_at(ns, x, t, p)
            for (shape, sign), p in zip(self._terms, parts)
        ]

    def _formula(self, ns, x, t, p):
        return fold(ns, self._values(ns, x, t, p), self.blend) - self.margin

    def worst_shape(self, x, t=0.0):
        """``avoid[k] (kind)`` or ``stay_inside[k] (kind)``: the shape whose term of ``h`` is
        smallest at the point ``x`` (d,), for an error message."""
        values = self._values(NUMPY, [np.array([c], dtype=float) for c in x], t, self.params())
        k = int(np.argmin([float(np.ravel(v)[0]) for v in values]))
        n_avoid = len(self.avoid)
        group, i = ("avoid", k) if k < n_avoid else ("stay_inside", k - n_avoid)
        return f"{group}[{i}] ({self.shapes[k].kind})"

    def h(self, X, t=0.0):
        """Barrier function ``h(x, t)`` on batched points (exact SDFs).

        Parameters
        ----------
        X : array, shape (n, d)
        t : float or array, shape (n,)

        Returns
        -------
        array, shape (n,)
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        # each shape's parameters once, as floats: indexing them in the formulas then costs no
        # array scalars, and float arithmetic is numpy's to the bit
        parts = [s.params().tolist() for s, _ in self._terms]
        values = self._signed(NUMPY, [X[:, i] for i in range(self.dim)], t, parts)
        h = fold(NUMPY, values, self.blend) - self.margin
        return h if np.shape(h) == (len(X),) else np.broadcast_to(h, len(X)).copy()

    def casadi_function(self):
        """CasADi function ``(x (d,), t, p (n_params,)) -> (h, dh/dx (d,), dh/dt)``, built once."""
        if self._casadi is None:
            x = ca.SX.sym("x", self.dim)
            t = ca.SX.sym("t")
            p = ca.SX.sym("p", len(self.params()))
            h = self._formula(CASADI, [x[i] for i in range(self.dim)], t, p)
            self._casadi = ca.Function(
                "h",
                [x, t, p],
                [h, ca.gradient(h, x), ca.gradient(h, t)],
                ["x", "t", "p"],
                ["h", "dh_dx", "dh_dt"],
            )
        return self._casadi

    def tail_lower_bound(self, center, t0, radius):
        """Lower bound of ``h(x, t)`` over the ball ``|x - center| <= radius`` for all ``t >= t0``:
        a float for one ball (``center`` of shape (d,)), or one per ball for ``center`` of shape
        (n, d) and ``radius`` a float or of shape (n,) (shape (n,)).

        Uses ``smin >= min - k/6`` per fold, the 1-Lipschitz property in ``x``, and for moving
        shapes the closest approach of their bounding sphere. Stay-inside shapes must be static
        (a moving one is given ``-inf``: the motion cannot be proved to stay inside it forever).
        """
        X = np.asarray(center, dtype=float)
        values = []
        for shape, sign in self._terms:
            if sign < 0 and shape.speed > 0:
                values = [np.full(X.shape[:-1], -np.inf)]
                break
            values.append(sign * np.asarray(shape.min_distance_after(X, t0)))
        bound = np.min(values, axis=0) - (len(self._terms) - 1) * self.blend / 6.0 - self.margin - radius
        return bound if X.ndim > 1 else float(bound)
