"""Signed distance functions (SDFs) of geometric primitives.

Each formula is written once, over an *array namespace* ``ns`` (:data:`NUMPY` or :data:`CASADI`)
and a point given as a list of its ``d`` coordinates, so the same code evaluates batched numpy
arrays (each coordinate of shape (n,)) and CasADi expressions with exact derivatives.

Every ``sdf`` here is 1-Lipschitz and is either the exact signed distance or a lower bound of it
outside the shape while exact inside (polytope, cone): so ``sdf > 0`` proves a point is outside and
``-sdf`` is the exact (or a lower bound of the) distance to the boundary from inside.

The CasADi namespace replaces the Euclidean norm by ``sqrt(|v|^2 + eps^2) - eps`` (``eps = 1e-7``)
so that gradients exist at ``v = 0``; this changes a value by less than ``eps``. The numpy
namespace, which the certificate uses, is exact.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import FieldError


@dataclass(frozen=True)
class Namespace:
    """The few elementary functions the SDF formulas need."""

    sqrt: object
    fmax: object
    fmin: object
    fabs: object
    eps: float
    cube: object


CUBE_SKIPS_ZEROS = 64
"""Entries from which :func:`_cube` leaves the zeros as they are: fewer cost more to mask than
their powers do."""


def _cube(x):
    """``x ** 3`` to the bit, with the zeros of large arrays left as they are (``(+-0)^3`` is
    itself) instead of raised: libm's ``pow`` takes a slow path at 0, several times a power
    elsewhere, and the smooth minimum's cubic is 0 wherever its terms are a blend apart."""
    if np.size(x) < CUBE_SKIPS_ZEROS:
        return x**3
    out = np.array(x, dtype=float)
    return np.power(out, 3, out=out, where=out != 0)


NUMPY = Namespace(np.sqrt, np.maximum, np.minimum, np.abs, 0.0, _cube)
"""The numpy namespace: exact, batched over points (the certificate's)."""
CASADI = Namespace(ca.sqrt, ca.fmax, ca.fmin, ca.fabs, 1e-7, lambda x: x**3)
"""The CasADi namespace: symbolic, the norm smoothed at 0 so that it has a gradient."""


def dot(a, b):
    """Inner product of two coordinate lists."""
    products = [ai * bi for ai, bi in zip(a, b)]
    out = products[0]
    for p in products[1:]:
        out = out + p
    return out


def norm(ns, v):
    """Euclidean norm of a coordinate list (smoothed at 0 in the CasADi namespace)."""
    if not ns.eps:  # numpy: exact, and two passes over the points fewer
        return ns.sqrt(dot(v, v))
    return ns.sqrt(dot(v, v) + ns.eps**2) - ns.eps


def _vector(name, value, dim=None):
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise FieldError(name, f"must be a non-empty list of finite numbers, got {value!r}")
    if dim is not None and v.size != dim:
        raise FieldError(name, f"must have {dim} coordinates, got {v.size}")
    return v


def _shown(value):
    """A constructor argument as :meth:`Shape.__repr__` writes it: arrays as lists."""
    return repr(value.tolist()) if isinstance(value, np.ndarray) else repr(value)


def _positive(name, value):
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise FieldError(name, f"must be > 0, got {value!r}")
    return v


class Shape:
    """A primitive with a parameter vector ``p`` and an SDF formula ``sdf(ns, x, p)``.

    The parameters (positions, sizes) are inputs of the CasADi function built from the formula, so
    a planner can move or resize a shape without rebuilding anything.
    """

    kind = "shape"
    dim: int

    def params(self):
        """Parameter vector, shape (n_params,)."""
        raise NotImplementedError

    def sdf(self, ns, x, p):
        """Signed distance at point ``x`` (list of ``dim`` coordinates) for parameters ``p``."""
        raise NotImplementedError

    def sdf_at(self, ns, x, t, p):
        """Signed distance at point ``x`` and time ``t`` (static shapes ignore ``t``)."""
        return self.sdf(ns, x, p)

    speed = 0.0
    """Bound on ``|d sdf / dt|``: how fast the shape moves."""

    exact = True
    """True if ``sdf`` is the exact signed distance, False if outside it is only a lower bound."""

    def bounding_sphere(self):
        """``(center (d,), radius)`` of a ball that contains the shape, or ``None`` if unbounded."""
        return None

    def min_distance_after(self, x, t0):
        """Lower bound of ``inf_{t >= t0} sdf(x, t)`` for a point ``x`` of shape (dim,) (a float),
        or for each of the points ``x`` of shape (n, dim) (shape (n,))."""
        X = np.asarray(x, float)
        d = self(X.reshape(-1, self.dim))
        return d if X.ndim > 1 else float(d[0])

    def __repr__(self):
        args = inspect.signature(type(self).__init__).parameters
        shown = (f"{name}={_shown(getattr(self, name))}" for name in list(args)[1:])
        return f"{type(self).__name__}({', '.join(shown)})"

    def __eq__(self, other):
        """Equal shapes are the same set: of one kind, with equal parameters."""
        if not isinstance(other, Shape):
            return NotImplemented
        return self.kind == other.kind and np.array_equal(self.params(), other.params())

    def __hash__(self):
        return hash((self.kind, self.params().tobytes()))

    def __call__(self, X, t=0.0):
        """Signed distance of points.

        Parameters
        ----------
        X : array, shape (n, dim)
        t : float or array, shape (n,)

        Returns
        -------
        array, shape (n,)
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        return self.sdf_at(NUMPY, [X[:, i] for i in range(self.dim)], t, self.params())


class Sphere(Shape):
    """Ball ``|x - center| <= radius`` in any dimension."""

    kind = "sphere"

    def __init__(self, center, radius):
        self.center = _vector("center", center)
        self.radius = _positive("radius", radius)
        self.dim = self.center.size

    def params(self):
        return np.concatenate([self.center, [self.radius]])

    def sdf(self, ns, x, p):
        d = self.dim
        return norm(ns, [x[i] - p[i] for i in range(d)]) - p[d]

    def bounding_sphere(self):
        return self.center, self.radius


class Box(Shape):
    """Axis-aligned box ``|x_i - center_i| <= half_extents_i``, corners rounded by ``rounding``
    (the outer size stays ``half_extents``), in any dimension."""

    kind = "box"

    def __init__(self, center, half_extents, rounding=0.0):
        self.center = _vector("center", center)
        self.half_extents = _vector("half_extents", half_extents, self.center.size)
        if np.any(self.half_extents <= 0):
            raise FieldError("half_extents", f"must all be > 0, got {self.half_extents.tolist()}")
        self.rounding = float(rounding)
        if not 0.0 <= self.rounding < self.half_extents.min():
            raise FieldError("rounding", f"must be >= 0 and < the smallest half extent, got {rounding!r}")
        self.dim = self.center.size

    def params(self):
        return np.concatenate([self.center, self.half_extents, [self.rounding]])

    def sdf(self, ns, x, p):
        d = self.dim
        r = p[2 * d]
        q = [ns.fabs(x[i] - p[i]) - p[d + i] + r for i in range(d)]
        inside = q[0]
        for qi in q[1:]:
            inside = ns.fmax(inside, qi)
        return norm(ns, [ns.fmax(qi, 0) for qi in q]) + ns.fmin(inside, 0) - r

    def bounding_sphere(self):
        return self.center, float(np.linalg.norm(self.half_extents))


def _segment_frame(ns, x, a, b):
    """Axial coordinate along ``a -> b`` (unit length from ``a``), its length, and the radial
    offset vector of ``x``."""
    ba = [bi - ai for ai, bi in zip(a, b)]
    length = ns.sqrt(dot(ba, ba))
    pa = [xi - ai for xi, ai in zip(x, a)]
    axial = dot(pa, ba) / length
    radial = [pi - axial * bai / length for pi, bai in zip(pa, ba)]
    return axial, length, radial


class _AroundSegment(Shape):
    """A shape given by a segment ``a -> b`` and a ``radius``; parameters ``[a, b, radius]``."""

    def __init__(self, a, b, radius):
        self.a = _vector("a", a)
        self.b = _vector("b", b, self.a.size)
        if np.linalg.norm(self.b - self.a) == 0:
            raise FieldError("a", "and b must differ (use a sphere for a single point)")
        self.radius = _positive("radius", radius)
        self.dim = self.a.size

    def params(self):
        return np.concatenate([self.a, self.b, [self.radius]])


class Capsule(_AroundSegment):
    """Points within ``radius`` of the segment ``a -> b`` (any dimension)."""

    kind = "capsule"

    def sdf(self, ns, x, p):
        d = self.dim
        a, b = [p[i] for i in range(d)], [p[d + i] for i in range(d)]
        ba = [bi - ai for ai, bi in zip(a, b)]
        pa = [xi - ai for xi, ai in zip(x, a)]
        lam = ns.fmin(ns.fmax(dot(pa, ba) / dot(ba, ba), 0), 1)
        return norm(ns, [pi - lam * bai for pi, bai in zip(pa, ba)]) - p[2 * d]

    def bounding_sphere(self):
        return 0.5 * (self.a + self.b), 0.5 * float(np.linalg.norm(self.b - self.a)) + self.radius


class Cylinder(_AroundSegment):
    """Finite solid cylinder of ``radius`` whose axis is the segment ``a -> b`` (flat caps)."""

    kind = "cylinder"

    def __init__(self, a, b, radius):
        super().__init__(a, b, radius)
        if self.dim < 2:
            raise ValueError("a cylinder needs at least 2 dimensions")

    def sdf(self, ns, x, p):
        d = self.dim
        axial, length, radial = _segment_frame(ns, x, [p[i] for i in range(d)], [p[d + i] for i in range(d)])
        d_rad = norm(ns, radial) - p[2 * d]
        d_ax = ns.fabs(axial - 0.5 * length) - 0.5 * length
        return ns.fmin(ns.fmax(d_rad, d_ax), 0) + norm(ns, [ns.fmax(d_rad, 0), ns.fmax(d_ax, 0)])

    def bounding_sphere(self):
        return 0.5 * (self.a + self.b), float(np.hypot(0.5 * np.linalg.norm(self.b - self.a), self.radius))


class HalfSpace(Shape):
    """Half-space ``normal . x <= offset`` (the shape is the side the normal points away from)."""

    kind = "halfspace"

    def __init__(self, normal, offset):
        self.normal = _vector("normal", normal)
        if np.linalg.norm(self.normal) == 0:
            raise FieldError("normal", "must not be the zero vector")
        self.offset = float(offset)
        if not np.isfinite(self.offset):
            raise FieldError("offset", f"must be finite, got {offset!r}")
        self.dim = self.normal.size

    def params(self):
        n = np.sqrt(self.normal @ self.normal)  # np.linalg.norm's formula, without its checks
        return np.concatenate([self.normal / n, [self.offset / n]])

    def sdf(self, ns, x, p):
        return dot(x, [p[i] for i in range(self.dim)]) - p[self.dim]


class Polytope(Shape):
    """Convex polytope ``A x <= b``. The SDF is ``max_i (A_i x - b_i) / |A_i|``: exact inside,
    a lower bound of the distance outside (near vertices)."""

    kind = "polytope"
    exact = False

    def __init__(self, A, b):
        try:
            A = np.atleast_2d(np.asarray(A, dtype=float))
            b = np.asarray(b, dtype=float).reshape(-1)
        except ValueError:
            raise FieldError(
                "A", "must be rows of equal length, one per face, and b one number per face"
            ) from None
        if A.ndim != 2 or A.shape[0] != b.size or A.size == 0:
            raise FieldError("A", f"must have shape (m, d) and b shape (m,), got {A.shape} and {b.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise FieldError("A", "and b must be finite")
        rows = np.linalg.norm(A, axis=1)
        if np.any(rows == 0):
            raise ValueError("every row of A must be non-zero")
        self.A, self.b = A / rows[:, None], b / rows
        self.dim = A.shape[1]

    def params(self):
        return np.concatenate([self.A.ravel(), self.b])

    def sdf(self, ns, x, p):
        m, d = self.A.shape
        out = None
        for j in range(m):
            v = dot(x, [p[j * d + i] for i in range(d)]) - p[m * d + j]
            out = v if out is None else ns.fmax(out, v)
        return out


class Cone(Shape):
    """Truncated cone (frustum): along the unit axis from ``base`` for ``height``, its radius grows
    linearly from ``base_radius`` to ``top_radius``. The paper's "circles along an axis whose radius
    depends on height", with the 1-Lipschitz SDF
    ``max((rho - r(xi)) cos(alpha), -xi, xi - height)``, exact for points nearest the side wall."""

    kind = "cone"
    exact = False

    def __init__(self, base, axis, height, base_radius, top_radius):
        self.base = _vector("base", base)
        if self.base.size < 2:
            raise ValueError("a cone needs at least 2 dimensions")
        axis = _vector("axis", axis, self.base.size)
        if np.linalg.norm(axis) == 0:
            raise FieldError("axis", "must not be the zero vector")
        self.axis = axis / np.linalg.norm(axis)
        self.height = _positive("height", height)
        self.base_radius = float(base_radius)
        self.top_radius = float(top_radius)
        if min(self.base_radius, self.top_radius) < 0 or max(self.base_radius, self.top_radius) <= 0:
            raise FieldError("base_radius", "and top_radius must be >= 0 and not both 0")
        self.dim = self.base.size

    def params(self):
        return np.concatenate([self.base, self.axis, [self.height, self.base_radius, self.top_radius]])

    def sdf(self, ns, x, p):
        d = self.dim
        base, axis = [p[i] for i in range(d)], [p[d + i] for i in range(d)]
        height, r0, r1 = p[2 * d], p[2 * d + 1], p[2 * d + 2]
        pa = [xi - bi for xi, bi in zip(x, base)]
        xi = dot(pa, axis)
        rho = norm(ns, [pi - xi * ai for pi, ai in zip(pa, axis)])
        slope = (r1 - r0) / height
        side = (rho - r0 - slope * xi) / ns.sqrt(1 + slope**2)
        return ns.fmax(side, ns.fmax(-xi, xi - height))

    def bounding_sphere(self):
        return self.base + 0.5 * self.height * self.axis, float(
            np.hypot(0.5 * self.height, max(self.base_radius, self.top_radius))
        )


class Moving(Shape):
    """A shape translating with constant ``velocity``: ``sdf(x, t) = shape.sdf(x - velocity t)``.

    Its SDF changes with time at most at rate ``|velocity|`` (the Lipschitz constant in ``t``).
    Only bounded shapes with an exact SDF can move: :meth:`min_distance_after` bounds the SDF by the
    distance to the bounding sphere, which a mere lower bound of the distance need not exceed.
    """

    kind = "moving"

    def __init__(self, shape, velocity):
        if isinstance(shape, Moving):
            raise ValueError("a moving shape cannot be moved again")
        self.shape = shape
        self.velocity = _vector("velocity", velocity, shape.dim)
        if shape.bounding_sphere() is None:
            raise ValueError(f"a {shape.kind} is unbounded and cannot move")
        if not shape.exact:
            raise ValueError(
                f"a {shape.kind}'s SDF is only a lower bound of the distance outside it, "
                f"so its future distance cannot be bounded: it cannot move"
            )
        self.dim = shape.dim
        self.kind = f"moving {shape.kind}"
        self.speed = float(np.linalg.norm(self.velocity))
        self._n_shape = len(shape.params())

    def params(self):
        return np.concatenate([self.shape.params(), self.velocity])

    def sdf_at(self, ns, x, t, p):
        n = self._n_shape
        v = [p[n + i] for i in range(self.dim)]
        return self.shape.sdf(ns, [xi - vi * t for xi, vi in zip(x, v)], p[:n])

    def bounding_sphere(self):
        """The moving shape's ball at ``t = 0``."""
        return self.shape.bounding_sphere()

    def min_distance_after(self, x, t0):
        """Lower bound of ``inf_{t >= t0} sdf(x, t)`` for a point ``x`` of shape (dim,) (a float),
        or for each of the points ``x`` of shape (n, dim) (shape (n,))."""
        c, rho = self.shape.bounding_sphere()
        v = self.velocity
        X = np.asarray(x, float)
        r0 = X.reshape(-1, self.dim) - c - v * t0  # (n, dim)
        vv = float(v @ v)
        s = np.zeros(len(r0)) if vv == 0 else np.maximum(0.0, r0 @ v / vv)
        d = np.sqrt(np.sum((r0 - s[:, None] * v) ** 2, axis=1)) - rho
        return d if X.ndim > 1 else float(d[0])
