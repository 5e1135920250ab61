"""Specification of cdmp.shapes: one SDF formula per shape, evaluated identically by numpy and
CasADi; exact where it claims to be, a lower bound of the distance where it does not; 1-Lipschitz."""

import copy

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial import cKDTree

from cdmp import Box, Capsule, Cone, Cylinder, HalfSpace, Moving, Polytope, Sphere
from cdmp.shapes import CASADI, CUBE_SKIPS_ZEROS, NUMPY


def regular_polygon(n, radius, center):
    """Polytope of a regular ``n``-gon with circumradius ``radius``; also returns its vertices."""
    angles = 2 * np.pi * (np.arange(n) + 0.5) / n
    vertices = center + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    normals_angles = 2 * np.pi * (np.arange(n) + 1.0) / n
    A = np.stack([np.cos(normals_angles), np.sin(normals_angles)], axis=1)
    b = np.einsum("ij,ij->i", A, vertices)  # each edge passes through vertex i and i + 1
    return Polytope(3 * A, 3 * b), vertices  # unnormalised rows: the constructor normalises


TETRAHEDRON_VERTICES = np.array([[0.0, 0.0, 0.0], [1.2, 0.0, 0.0], [0.0, 1.2, 0.0], [0.0, 0.0, 1.2]]) - 0.3


def tetrahedron():
    """Polytope of :data:`TETRAHEDRON_VERTICES`: x, y, z >= -0.3 and x + y + z <= 0.3."""
    A = np.array([[-1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0], [1.0, 1.0, 1.0]])
    return Polytope(A, [0.3, 0.3, 0.3, 0.3])


SHAPES = {
    "sphere 2d": Sphere([0.2, -0.1], 0.7),
    "sphere 3d": Sphere([0.2, -0.1, 0.3], 0.7),
    "box 2d": Box([0.1, 0.3], [0.8, 0.5]),
    "rounded box 2d": Box([0.1, 0.3], [0.8, 0.5], rounding=0.3),
    "box 3d": Box([0.1, 0.3, -0.2], [0.8, 0.5, 0.3]),
    "rounded box 3d": Box([0.1, 0.3, -0.2], [0.8, 0.5, 0.3], rounding=0.2),
    "capsule 2d": Capsule([-0.5, 0.2], [0.7, -0.4], 0.3),
    "capsule 3d": Capsule([-0.5, 0.2, 0.1], [0.7, -0.4, 0.5], 0.3),
    "cylinder 2d": Cylinder([-0.5, 0.2], [0.7, -0.4], 0.3),
    "cylinder 3d": Cylinder([-0.5, 0.2, 0.1], [0.7, -0.4, 0.5], 0.4),
    "halfspace 2d": HalfSpace([3.0, 4.0], 5.0),
    "halfspace 3d": HalfSpace([1.0, -2.0, 2.0], -1.0),
    "pentagon": regular_polygon(5, 0.8, np.array([0.1, -0.2]))[0],
    "tetrahedron": tetrahedron(),
    "cone 2d": Cone([0.0, -0.5], [1.0, 1.0], 1.5, 0.6, 0.2),
    "frustum 3d": Cone([0.1, -0.2, -0.5], [0.3, 0.2, 1.0], 1.2, 0.6, 0.2),
    "pointed cone 3d": Cone([0.0, 0.0, -0.5], [0.0, 0.0, 1.0], 1.0, 0.5, 0.0),
    "moving sphere 3d": Moving(Sphere([0.2, -0.1, 0.3], 0.5), [0.4, -0.3, 0.1]),
    "moving box 2d": Moving(Box([0.1, 0.3], [0.8, 0.5], rounding=0.1), [-0.5, 0.2]),
    "moving capsule 3d": Moving(Capsule([-0.5, 0.2, 0.1], [0.7, -0.4, 0.5], 0.3), [0.0, 0.0, 1.0]),
    "moving cylinder 3d": Moving(Cylinder([-0.5, 0.2, 0.1], [0.7, -0.4, 0.5], 0.4), [0.3, 0.3, 0.0]),
}
STATIC = {name: s for name, s in SHAPES.items() if not isinstance(s, Moving)}
BOUNDED = {name: s for name, s in STATIC.items() if s.bounding_sphere() is not None}

_CASADI_FUNCTIONS = {}


def casadi_sdf(shape):
    """CasADi ``(x (d,), t, p) -> (sdf, d sdf / dx)`` built from the shape's formula (cached)."""
    key = id(shape)
    if key not in _CASADI_FUNCTIONS:
        x, t, p = ca.SX.sym("x", shape.dim), ca.SX.sym("t"), ca.SX.sym("p", len(shape.params()))
        value = shape.sdf_at(CASADI, [x[i] for i in range(shape.dim)], t, p)
        _CASADI_FUNCTIONS[key] = ca.Function("sdf", [x, t, p], [value, ca.gradient(value, x)])
    return _CASADI_FUNCTIONS[key]


def points(dim, n, bound=2.5):
    return arrays(np.float64, (n, dim), elements=st.floats(-bound, bound, allow_nan=False))


TIMES = st.floats(-2.0, 2.0, allow_nan=False)
FAST = settings(max_examples=30, deadline=None)


# ------------------------------------------------------------------ numpy and CasADi are one formula


@pytest.mark.parametrize("name", SHAPES)
@FAST
@given(data=st.data(), t=TIMES)
def test_numpy_and_casadi_evaluations_agree(name, data, t):
    shape = SHAPES[name]
    X = data.draw(points(shape.dim, 8))
    f = casadi_sdf(shape)
    symbolic = np.array([float(f(x, t, shape.params())[0]) for x in X])
    np.testing.assert_allclose(symbolic, shape(X, t), rtol=0, atol=1e-6)


def central_difference(shape, x, t, step):
    e = np.eye(shape.dim) * step
    return (shape(x + e, t) - shape(x - e, t)) / (2 * step)


@pytest.mark.parametrize("name", SHAPES)
@FAST
@given(data=st.data(), t=TIMES)
def test_casadi_gradient_equals_central_differences_away_from_kinks(name, data, t):
    shape = SHAPES[name]
    # The CasADi norm is smoothed by eps = 1e-7, which blurs seams (a rounded box's face/corner
    # boundary) over that width and turns the gradient by about eps / distance near edges.
    # Hypothesis favours round numbers that land exactly on seams: shift off their lattice.
    x = data.draw(points(shape.dim, 1))[0] + np.sqrt([2.0, 3.0, 5.0][: shape.dim]) * 1e-3
    fine = central_difference(shape, x, t, 1e-6)
    # kinks and strongly curved stretches show as a disagreement between two step sizes
    assume(np.allclose(fine, central_difference(shape, x, t, 1e-4), rtol=0, atol=1e-7))
    gradient = np.asarray(casadi_sdf(shape)(x, t, shape.params())[1]).ravel()
    # each smoothed norm shifts the value it feeds by up to eps, which turns the gradient of the
    # norm around it by up to eps / |that norm|: two nested norms, at distance |h| from the shape
    smoothing = 2 * CASADI.eps / max(abs(float(shape(x[None], t)[0])), 1e-3)
    np.testing.assert_allclose(gradient, fine, rtol=0, atol=1e-6 + smoothing)


RESHAPED = {
    "sphere 3d": Sphere([1.0, 0.5, -0.2], 0.3),
    "rounded box 2d": Box([-0.4, 0.2], [0.3, 0.6], rounding=0.1),
    "capsule 3d": Capsule([0.0, 0.0, 0.0], [0.2, 0.9, -0.3], 0.15),
    "cylinder 3d": Cylinder([0.3, 0.0, 0.0], [0.3, 0.0, 1.0], 0.25),
    "pentagon": regular_polygon(5, 0.4, np.array([0.5, 0.5]))[0],
    "frustum 3d": Cone([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.8, 0.1, 0.5),
}
"""A shape of the same kind as ``SHAPES[name]`` elsewhere and of another size."""


@pytest.mark.parametrize("name", RESHAPED)
def test_casadi_function_takes_new_shape_parameters_without_rebuilding(name):
    shape, moved = SHAPES[name], RESHAPED[name]
    f = casadi_sdf(shape)
    X = random_points(shape.dim, -2, 2, n=20)
    symbolic = np.array([float(f(x, 0.0, moved.params())[0]) for x in X])
    np.testing.assert_allclose(symbolic, moved(X), rtol=0, atol=1e-6)


# ------------------------------------------------------------------ 1-Lipschitz


@pytest.mark.parametrize("name", SHAPES)
@FAST
@given(data=st.data(), t=TIMES)
def test_every_sdf_is_1_lipschitz(name, data, t):
    shape = SHAPES[name]
    X, Y = data.draw(points(shape.dim, 16)), data.draw(points(shape.dim, 16))
    assert np.all(np.abs(shape(X, t) - shape(Y, t)) <= np.linalg.norm(X - Y, axis=1) + 1e-9)


# ------------------------------------------------------------------ exactness against brute force


def sample_box_surface(lo, hi, step):
    """Points on the surface of the box ``[lo, hi]`` (any dimension) on a grid of ``step``."""
    d = len(lo)
    axes = [np.linspace(a, b, max(2, int(np.ceil((b - a) / step)) + 1)) for a, b in zip(lo, hi)]
    faces = []
    for i in range(d):
        grids = np.meshgrid(*[axes[j] for j in range(d) if j != i], indexing="ij")
        rest = np.stack([g.ravel() for g in grids], axis=1)
        for value in (lo[i], hi[i]):
            faces.append(np.insert(rest, i, value, axis=1))
    return np.concatenate(faces)


def polyline_distance(vertices, X, closed=True):
    """Exact distance from each point of X (n, d) to the polyline through ``vertices`` (k, d)."""
    if closed:
        vertices = np.vstack([vertices, vertices[:1]])
    a, ab = vertices[:-1], np.diff(vertices, axis=0)
    a, ab = a[np.any(ab != 0, axis=1)], ab[np.any(ab != 0, axis=1)]  # e.g. a cone's pointed top
    out = []
    for chunk in np.array_split(X, max(1, len(X) * len(a) // 200_000)):
        offset = chunk[:, None, :] - a
        lam = np.clip(np.einsum("nmd,md->nm", offset, ab) / np.einsum("md,md->m", ab, ab), 0, 1)
        out.append(np.linalg.norm(offset - lam[..., None] * ab, axis=2).min(axis=1))
    return np.concatenate(out)


def sample_triangle(a, b, c, step):
    """Points of the triangle ``a, b, c`` (each shape (d,)) on a grid of about ``step``."""
    n = int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a)) / step)) + 1
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    keep = u + v <= 1
    return a + u[keep, None] * (b - a) + v[keep, None] * (c - a)


def distance_to(surface, X):
    """Distance from each point of X (n, d) to the nearest sample of ``surface`` (m, d)."""
    return cKDTree(surface).query(X)[0]


def random_points(dim, lo, hi, n=3000, seed=0):
    """Points uniform in the box ``[lo, hi]``; shape (n, dim)."""
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, dim))


def assert_exact(shape, X, inside, distance, tol):
    """``sdf = distance`` outside and ``-distance`` inside, within ``tol``."""
    expected = np.where(inside, -distance, distance)
    error = np.abs(shape(X) - expected)
    assert error.max() <= tol, (
        f"worst point {X[error.argmax()]}: sdf {shape(X)[error.argmax()]}, "
        f"expected {expected[error.argmax()]}"
    )


def assert_exact_inside_lower_bound_outside(shape, X, inside, distance, tol):
    """Exact inside; outside, positive and at most the distance to the sampled surface (which is
    itself at least the true distance, so no tolerance is needed)."""
    assert_exact(shape, X[inside], np.ones(inside.sum(), bool), distance[inside], tol)
    sdf = shape(X[~inside])
    assert np.all(sdf > 0)
    assert np.all(sdf <= distance[~inside] + 1e-12)


def test_sphere_sdf_is_the_exact_signed_distance():
    shape = SHAPES["sphere 3d"]
    c, r = shape.center, shape.radius
    rng = np.random.default_rng(1)
    u = rng.normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rho = rng.uniform(0, 3, size=500)
    np.testing.assert_allclose(shape(c + rho[:, None] * u), rho - r, rtol=0, atol=1e-12)
    # brute force: Fibonacci lattice on the surface (covering radius < 0.01 for 1e5 points)
    k = np.arange(100_000) + 0.5
    polar, azimuth = np.arccos(1 - 2 * k / k.size), np.pi * (1 + 5**0.5) * k
    surface = c + r * np.stack(
        [np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1
    )
    X = random_points(3, c - 2, c + 2)
    assert_exact(shape, X, np.linalg.norm(X - c, axis=1) <= r, distance_to(surface, X), tol=0.01)


def test_box_2d_sdf_is_the_exact_signed_distance_to_its_rectangle():
    shape = SHAPES["box 2d"]
    lo, hi = shape.center - shape.half_extents, shape.center + shape.half_extents
    X = random_points(2, lo - 1, hi + 1)
    inside = np.all((X >= lo) & (X <= hi), axis=1)
    corners = np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])
    assert_exact(shape, X, inside, polyline_distance(corners, X), tol=1e-12)


def test_box_3d_sdf_is_the_exact_signed_distance_to_its_sampled_surface():
    shape = SHAPES["box 3d"]
    lo, hi = shape.center - shape.half_extents, shape.center + shape.half_extents
    step = 0.006  # the grid's covering radius is step / sqrt(2)
    X = random_points(3, lo - 1, hi + 1)
    inside = np.all((X >= lo) & (X <= hi), axis=1)
    assert_exact(shape, X, inside, distance_to(sample_box_surface(lo, hi, step), X), tol=step)


def test_box_sdf_known_values():
    shape = SHAPES["box 3d"]  # center (0.1, 0.3, -0.2), half extents (0.8, 0.5, 0.3)
    c = shape.center
    assert shape(c)[0] == pytest.approx(-0.3)
    assert shape(c + [0.0, 0.0, 0.5])[0] == pytest.approx(0.2)
    assert shape(c + [0.9, 0.6, 0.4])[0] == pytest.approx(np.sqrt(0.1**2 * 3))
    assert shape(c + [0.7, 0.0, 0.0])[0] == pytest.approx(-0.1)


def rounded_rectangle_boundary(center, half, r, n):
    """Vertices of the closed boundary of a 2-D rectangle of half extents ``half`` whose corners
    are rounded by ``r``, each quarter circle as ``n`` points (chord error ``r (pi / 4 (n - 1))^2 / 2``)."""
    inner = half - r
    arcs = []
    for corner, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        a = np.linspace(0, np.pi / 2, n) + corner * np.pi / 2
        arcs.append(center + [sx * inner[0], sy * inner[1]] + r * np.stack([np.cos(a), np.sin(a)], 1))
    return np.concatenate(arcs)  # consecutive arcs are joined by the straight edges


def test_rounded_box_sdf_is_the_exact_signed_distance():
    shape = SHAPES["rounded box 2d"]
    c, half, r = shape.center, shape.half_extents, shape.rounding
    X = random_points(2, c - half - 1, c + half + 1)
    to_inner = np.linalg.norm(X - np.clip(X, c - half + r, c + half - r), axis=1)
    n = 1000
    distance = polyline_distance(rounded_rectangle_boundary(c, half, r, n), X)
    assert_exact(shape, X, to_inner <= r, distance, tol=r * (np.pi / (4 * (n - 1))) ** 2 / 2 + 1e-12)


def test_rounded_box_3d_corner_and_faces_known_values():
    shape = SHAPES["rounded box 3d"]  # half extents (0.8, 0.5, 0.3), rounding 0.2
    c, half, r = shape.center, shape.half_extents, shape.rounding
    inner_corner = c + half - r
    u = np.array([1.0, 2.0, 3.0]) / np.sqrt(14)
    for rho in (0.0, 0.1, 0.2, 0.5, 2.0):  # the rounded corner is a ball of radius r
        assert shape(inner_corner + rho * u)[0] == pytest.approx(rho - r, abs=1e-12)
    assert shape(c + [0.0, 0.0, 0.35])[0] == pytest.approx(0.05)  # faces keep the outer size
    assert shape(c + [0.0, 0.45, 0.0])[0] == pytest.approx(-0.05)


def segment_distance(a, b, X, n=20_000):
    """Distance from X (m, d) to the segment a -> b by dense sampling (too large by at most
    ``|b - a| / (2 (n - 1))``)."""
    return distance_to(a + np.linspace(0, 1, n)[:, None] * (b - a), X)


@pytest.mark.parametrize("name", ["capsule 2d", "capsule 3d"])
def test_capsule_sdf_is_distance_to_its_segment_minus_radius(name):
    shape = SHAPES[name]
    X = random_points(shape.dim, np.minimum(shape.a, shape.b) - 1, np.maximum(shape.a, shape.b) + 1)
    # samples every |b - a| / 20000 along the segment are within half of that of any of its points
    np.testing.assert_allclose(
        shape(X),
        segment_distance(shape.a, shape.b, X) - shape.radius,
        rtol=0,
        atol=np.linalg.norm(shape.b - shape.a) / 20_000,
    )


def axial_radial(X, a, unit_axis):
    """Coordinates of X along the axis from ``a`` and distance from the axis line."""
    xi = (X - a) @ unit_axis
    rho = np.linalg.norm(X - a - xi[:, None] * unit_axis, axis=1)
    return xi, rho


def profile_distance(xi, rho, profile):
    """Distance in the half-plane (xi, rho >= 0) to the profile polyline (k, 2): for a solid of
    revolution the nearest surface point lies in the point's own half-plane."""
    return polyline_distance(profile, np.stack([xi, rho], axis=1), closed=False)


def test_cylinder_3d_sdf_is_the_exact_signed_distance():
    shape = SHAPES["cylinder 3d"]
    L, r = np.linalg.norm(shape.b - shape.a), shape.radius
    unit = (shape.b - shape.a) / L
    profile = np.array([[0.0, 0.0], [0.0, r], [L, r], [L, 0.0]])
    X = random_points(3, np.minimum(shape.a, shape.b) - 1, np.maximum(shape.a, shape.b) + 1)
    xi, rho = axial_radial(X, shape.a, unit)
    inside = (xi >= 0) & (xi <= L) & (rho <= r)
    assert_exact(shape, X, inside, profile_distance(xi, rho, profile), tol=1e-12)


def test_cylinder_2d_sdf_is_the_exact_signed_distance_to_its_rectangle():
    shape = SHAPES["cylinder 2d"]
    L, r = np.linalg.norm(shape.b - shape.a), shape.radius
    unit = (shape.b - shape.a) / L
    normal = np.array([-unit[1], unit[0]])
    corners = np.array(
        [shape.a + r * normal, shape.b + r * normal, shape.b - r * normal, shape.a - r * normal]
    )
    X = random_points(2, np.minimum(shape.a, shape.b) - 1, np.maximum(shape.a, shape.b) + 1)
    xi, rho = axial_radial(X, shape.a, unit)
    inside = (xi >= 0) & (xi <= L) & (rho <= r)
    assert_exact(shape, X, inside, polyline_distance(corners, X), tol=1e-12)


@pytest.mark.parametrize("name", ["halfspace 2d", "halfspace 3d"])
def test_halfspace_sdf_is_the_signed_distance_to_its_plane(name):
    shape = SHAPES[name]
    n = shape.normal / np.linalg.norm(shape.normal)
    on_plane = n * shape.offset / np.linalg.norm(shape.normal)
    X = random_points(shape.dim, -3, 3)
    expected = (X - on_plane) @ n  # positive on the side the normal points to, outside
    np.testing.assert_allclose(shape(X), expected, rtol=0, atol=1e-12)


def test_halfspace_contains_the_side_its_normal_points_away_from():
    shape = HalfSpace([3.0, 4.0], 5.0)  # 3x + 4y <= 5, distance 1 from the origin
    assert shape([0.0, 0.0])[0] == pytest.approx(-1.0)
    assert shape([0.6, 0.8])[0] == pytest.approx(0.0)
    assert shape([1.2, 1.6])[0] == pytest.approx(1.0)


def test_polygon_sdf_is_exact_inside_and_a_lower_bound_outside():
    shape, vertices = regular_polygon(5, 0.8, np.array([0.1, -0.2]))
    X = random_points(2, -2, 2)
    inside = np.all(X @ shape.A.T <= shape.b, axis=1)
    assert inside.sum() > 200
    assert_exact_inside_lower_bound_outside(shape, X, inside, polyline_distance(vertices, X), tol=1e-12)


def test_polygon_sdf_is_strictly_below_the_distance_beyond_a_vertex():
    shape, vertices = regular_polygon(5, 0.8, np.array([0.1, -0.2]))
    outward = (vertices[0] - [0.1, -0.2]) / 0.8
    assert shape(vertices[0] + outward)[0] < 0.9  # true distance 1


def test_tetrahedron_sdf_is_exact_inside_and_a_lower_bound_outside():
    shape = SHAPES["tetrahedron"]
    v = TETRAHEDRON_VERTICES
    step = 0.004
    surface = np.concatenate(
        [sample_triangle(v[i], v[j], v[k], step) for i, j, k in [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]]
    )
    X = np.concatenate([random_points(3, -1.0, 1.5), random_points(3, -0.3, 0.5, seed=1)])
    inside = np.all(X @ shape.A.T <= shape.b, axis=1)
    assert inside.sum() > 200
    assert_exact_inside_lower_bound_outside(shape, X, inside, distance_to(surface, X), tol=step)


def frustum_profile(height, r0, r1):
    return np.array([[0.0, 0.0], [0.0, r0], [height, r1], [height, 0.0]])


def sample_frustum_surface(shape, step):
    """Points on the 3-D surface of a cone: both caps and the side wall."""
    a = shape.axis
    e1 = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    rmax = max(shape.base_radius, shape.top_radius)
    n_az = int(2 * np.pi * rmax / step) + 1
    az = np.linspace(0, 2 * np.pi, n_az, endpoint=False)
    ring = np.cos(az)[:, None] * e1 + np.sin(az)[:, None] * e2
    pieces = []
    for xi, r in ((0.0, shape.base_radius), (shape.height, shape.top_radius)):
        for rho in np.linspace(0, r, int(r / step) + 2):
            pieces.append(shape.base + xi * a + rho * ring)
    slant = np.hypot(shape.height, shape.top_radius - shape.base_radius)
    for u in np.linspace(0, 1, int(slant / step) + 2):
        pieces.append(
            shape.base
            + u * shape.height * a
            + (shape.base_radius + u * (shape.top_radius - shape.base_radius)) * ring
        )
    return np.concatenate(pieces)


@pytest.mark.parametrize("name", ["frustum 3d", "pointed cone 3d"])
def test_cone_sdf_is_exact_inside_and_a_lower_bound_outside_of_its_sampled_surface(name):
    shape = SHAPES[name]
    step = 0.008
    surface = sample_frustum_surface(shape, step)
    c, R = shape.bounding_sphere()
    X = np.concatenate([random_points(3, c - R - 0.8, c + R + 0.8), random_points(3, c - R, c + R, seed=1)])
    xi, rho = axial_radial(X, shape.base, shape.axis)
    radius = shape.base_radius + xi / shape.height * (shape.top_radius - shape.base_radius)
    inside = (xi >= 0) & (xi <= shape.height) & (rho <= radius)
    assert inside.sum() > 200
    assert_exact_inside_lower_bound_outside(shape, X, inside, distance_to(surface, X), tol=2 * step)
    # and tightly, against the generating profile in the point's own half-plane
    d_profile = profile_distance(xi, rho, frustum_profile(shape.height, shape.base_radius, shape.top_radius))
    assert_exact_inside_lower_bound_outside(shape, X, inside, d_profile, tol=1e-12)


def test_cone_sdf_is_exact_outside_where_the_nearest_point_is_on_the_side_wall():
    shape = SHAPES["frustum 3d"]
    H, r0, r1 = shape.height, shape.base_radius, shape.top_radius
    e1 = np.cross(shape.axis, [1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    wall = np.array([H, r1 - r0]) / np.hypot(H, r1 - r0)
    outward = np.array([-wall[1], wall[0]])  # in the (xi, rho) half-plane
    for u in (0.1, 0.5, 0.9):
        for D in (0.01, 0.1, 0.3):
            xi, rho = np.array([u * H, r0 + u * (r1 - r0)]) + D * outward
            assert shape(shape.base + xi * shape.axis + rho * e1)[0] == pytest.approx(D, abs=1e-12)


def test_2d_cone_is_a_trapezoid_exact_inside_and_a_lower_bound_outside():
    shape = SHAPES["cone 2d"]
    a, H = shape.axis, shape.height
    n = np.array([-a[1], a[0]])
    corners = np.array(
        [
            shape.base + shape.base_radius * n,
            shape.base + H * a + shape.top_radius * n,
            shape.base + H * a - shape.top_radius * n,
            shape.base - shape.base_radius * n,
        ]
    )
    X = random_points(2, -1.5, 2.0)
    xi, rho = axial_radial(X, shape.base, a)
    radius = shape.base_radius + xi / H * (shape.top_radius - shape.base_radius)
    inside = (xi >= 0) & (xi <= H) & (rho <= radius)
    assert inside.sum() > 200
    assert_exact_inside_lower_bound_outside(shape, X, inside, polyline_distance(corners, X), tol=1e-12)


@pytest.mark.parametrize("name", BOUNDED)
def test_bounding_sphere_contains_the_shape(name):
    shape = BOUNDED[name]
    c, R = shape.bounding_sphere()
    X = random_points(shape.dim, c - R - 0.5, c + R + 0.5, n=20_000)
    assert np.all(np.linalg.norm(X[shape(X) <= 0] - c, axis=1) <= R + 1e-12)


# ------------------------------------------------------------------ moving shapes


@pytest.mark.parametrize("name", [n for n, s in SHAPES.items() if isinstance(s, Moving)])
@FAST
@given(data=st.data())
def test_moving_sdf_is_the_static_sdf_at_x_minus_v_t(name, data):
    moving = SHAPES[name]
    X = data.draw(points(moving.dim, 8))
    t = data.draw(arrays(np.float64, 8, elements=TIMES))
    np.testing.assert_allclose(
        moving(X, t), moving.shape(X - t[:, None] * moving.velocity), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(moving(X, t[0]), moving.shape(X - t[0] * moving.velocity), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", [n for n, s in SHAPES.items() if isinstance(s, Moving)])
@FAST
@given(data=st.data(), t1=TIMES, t2=TIMES)
def test_moving_sdf_changes_with_time_at_most_at_its_speed(name, data, t1, t2):
    moving = SHAPES[name]
    X = data.draw(points(moving.dim, 8))
    assert moving.speed == pytest.approx(np.linalg.norm(moving.velocity))
    assert np.all(np.abs(moving(X, t1) - moving(X, t2)) <= moving.speed * abs(t1 - t2) + 1e-9)


def test_static_shapes_ignore_time_and_have_zero_speed():
    for shape in STATIC.values():
        X = random_points(shape.dim, -2, 2, n=10)
        np.testing.assert_array_equal(shape(X, 5.0), shape(X))
        assert shape.speed == 0.0


@pytest.mark.parametrize("name", BOUNDED)
def test_every_shape_that_can_move_is_bounded_below_by_its_bounding_sphere(name):
    """``Moving.min_distance_after`` bounds the SDF by ``|x - c| - R`` at the closest approach of the
    bounding sphere: a shape may only move if its SDF really is at least that everywhere."""
    shape = BOUNDED[name]
    try:
        Moving(shape, np.ones(shape.dim))
    except ValueError:
        return  # refused: nothing is claimed
    c, R = shape.bounding_sphere()
    rng = np.random.default_rng(2)
    u = rng.normal(size=(4000, shape.dim))
    X = c + u / np.linalg.norm(u, axis=1, keepdims=True) * rng.uniform(0, R + 3, size=(4000, 1))
    assert np.all(shape(X) >= np.linalg.norm(X - c, axis=1) - R - 1e-12)


@pytest.mark.parametrize("name", [n for n, s in SHAPES.items() if isinstance(s, Moving)])
def test_moving_min_distance_after_is_a_lower_bound_over_future_times(name):
    moving = SHAPES[name]
    rng = np.random.default_rng(3)
    times = np.concatenate([np.linspace(0.5, 20, 4000), [1e3]])
    for x in rng.uniform(-3, 3, size=(20, moving.dim)):
        bound = moving.min_distance_after(x, 0.5)
        assert np.all(moving(np.repeat(x[None], len(times), 0), times) >= bound - 1e-12)


# ------------------------------------------------------------------ constructor validation


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: Sphere([0, 0], -1), "radius must be > 0, got -1"),
        (lambda: Sphere([], 1), "center"),
        (lambda: Sphere([0, np.nan], 1), "center"),
        (lambda: Box([0, 0], [1]), "half_extents must have 2 coordinates"),
        (lambda: Box([0, 0], [1, -1]), "half_extents must all be > 0"),
        (lambda: Box([0, 0], [1, 1], rounding=1.0), "rounding"),
        (lambda: Box([0, 0], [1, 1], rounding=-0.1), "rounding"),
        (lambda: Capsule([0, 0], [0, 0], 1), "a and b must differ"),
        (lambda: Capsule([0, 0], [1, 0, 0], 1), "b must have 2 coordinates"),
        (lambda: Capsule([0, 0], [1, 0], 0), "radius must be > 0"),
        (lambda: Cylinder([0], [1], 1), "at least 2 dimensions"),
        (lambda: Cylinder([0, 0], [0, 0], 1), "a and b must differ"),
        (lambda: Cylinder([0, 0], [1, 0], np.inf), "radius"),
        (lambda: HalfSpace([0, 0], 1), "normal"),
        (lambda: HalfSpace([1, 0], np.inf), "offset"),
        (lambda: Polytope(np.ones((3, 2)), [1, 1]), "A must have shape (m, d) and b shape (m,)"),
        (lambda: Polytope([[1, 0], [0, 0]], [1, 1]), "every row of A"),
        (lambda: Polytope([[1, np.nan]], [1]), "A and b must be finite"),
        (lambda: Cone([0], [1], 1, 1, 0), "at least 2 dimensions"),
        (lambda: Cone([0, 0], [0, 0], 1, 1, 0), "axis"),
        (lambda: Cone([0, 0], [0, 1], 0, 1, 0), "height must be > 0"),
        (lambda: Cone([0, 0], [0, 1], 1, -1, 1), "base_radius"),
        (lambda: Cone([0, 0], [0, 1], 1, 0, 0), "base_radius and top_radius"),
        (lambda: Moving(Sphere([0, 0], 1), [1, 0, 0]), "velocity must have 2 coordinates"),
        (lambda: Moving(HalfSpace([1, 0], 0), [1, 0]), "unbounded"),
        (lambda: Moving(Moving(Sphere([0, 0], 1), [1, 0]), [1, 0]), "moved again"),
        (lambda: Moving(Cone([0, 0], [0, 1], 1, 1, 0), [1, 0]), "cone's SDF is only a lower bound"),
    ],
)
def test_constructors_reject_bad_values_naming_the_field(build, message):
    with pytest.raises(ValueError) as info:
        build()
    assert message in str(info.value)


def test_params_have_the_documented_layout():
    assert SHAPES["sphere 2d"].params().tolist() == [0.2, -0.1, 0.7]
    assert len(SHAPES["rounded box 3d"].params()) == 7
    assert len(SHAPES["capsule 3d"].params()) == len(SHAPES["cylinder 3d"].params()) == 7
    np.testing.assert_allclose(SHAPES["halfspace 2d"].params(), [0.6, 0.8, 1.0])
    assert len(SHAPES["frustum 3d"].params()) == 9
    assert len(SHAPES["moving sphere 3d"].params()) == 4 + 3


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_a_shape_reads_back_from_its_repr_as_an_equal_shape(name):
    shape = SHAPES[name]
    # the same set, up to the rounding of a unit axis or normal normalised again
    again = eval(repr(shape), {k: v for k, v in globals().items() if isinstance(v, type)})
    assert again.kind == shape.kind and np.allclose(again.params(), shape.params(), rtol=0, atol=1e-15)
    assert repr(shape).startswith(type(shape).__name__ + "(")


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_shapes_built_alike_are_equal_with_equal_hashes(name):
    shape = SHAPES[name]
    twin = copy.deepcopy(shape)
    assert twin == shape and hash(twin) == hash(shape) and twin is not shape


def test_shapes_of_other_sizes_or_kinds_are_not_equal():
    assert Sphere([0, 0], 1) != Sphere([0, 0], 2)
    assert Sphere([0, 0], 1) != Moving(Sphere([0, 0], 1), [0, 0])
    assert Capsule([0, 0], [1, 0], 0.1) != Cylinder([0, 0], [1, 0], 0.1)


@pytest.mark.parametrize("n", [1, CUBE_SKIPS_ZEROS - 1, CUBE_SKIPS_ZEROS, 5000])
def test_the_numpy_cube_is_numpys_power_to_the_bit_zeros_and_their_signs_included(n):
    x = np.random.default_rng(n).uniform(-3, 3, n)
    x[::3] = 0.0
    x[1::7] = -0.0
    x[-1:] = np.nan
    x[2::11] = 1e-300  # underflows to 0
    x[5::13] = np.inf
    with np.errstate(under="ignore"):
        assert NUMPY.cube(x).tobytes() == (x**3).tobytes()
    assert NUMPY.cube(0.5) == 0.125
