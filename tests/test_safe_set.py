"""Specification of cdmp.safe_set: the paper's smin, the barrier h(x, t), its CasADi form, and the
lower bound of h over a ball for all future times used by the certificate after t_end."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cdmp import Box, Capsule, Cylinder, HalfSpace, Moving, SafeSet, Sphere, smin
from cdmp.safe_set import running_min
from cdmp.shapes import NUMPY

FINITE = st.floats(-1e3, 1e3, allow_nan=False)
BLEND = st.floats(0.0, 10.0, allow_nan=False)
FAST = settings(max_examples=60, deadline=None)


# ------------------------------------------------------------------ smooth minimum


@FAST
@given(a=FINITE, b=FINITE, k=BLEND)
def test_smin_is_a_lower_bound_of_min_and_at_most_k_over_6_below_it(a, b, k):
    value = smin(NUMPY, a, b, k)
    assert value <= min(a, b) + 1e-12
    assert value >= min(a, b) - k / 6 - 1e-12


@FAST
@given(a=FINITE, k=st.floats(1e-3, 10.0))
def test_smin_of_equal_values_is_exactly_k_over_6_below(a, k):
    assert smin(NUMPY, a, a, k) == pytest.approx(a - k / 6, abs=1e-9)


@FAST
@given(a=FINITE, b=FINITE, k=st.floats(1e-3, 10.0))
def test_smin_equals_min_once_the_arguments_differ_by_k(a, b, k):
    if abs(a - b) >= k:
        assert smin(NUMPY, a, b, k) == min(a, b)


@FAST
@given(a=FINITE, b=FINITE)
def test_smin_with_k_0_is_min(a, b):
    assert smin(NUMPY, a, b, 0.0) == min(a, b)


@FAST
@given(a=FINITE, b=FINITE, da=st.floats(-1, 1), db=st.floats(-1, 1), k=BLEND)
def test_smin_is_1_lipschitz_in_the_max_norm_of_its_arguments(a, b, da, db, k):
    change = abs(smin(NUMPY, a + da, b + db, k) - smin(NUMPY, a, b, k))
    assert change <= max(abs(da), abs(db)) + 1e-9


# ------------------------------------------------------------------ h


def mixed_safe_set(blend=0.3, margin=0.05):
    """3-D: avoid a sphere, a moving box and a capsule; stay inside a box and below a ceiling."""
    return SafeSet(
        avoid=[
            Sphere([0.5, 0.0, 0.0], 0.3),
            Moving(Box([-0.5, 0.5, 0.0], [0.2, 0.1, 0.3], rounding=0.05), [0.3, -0.2, 0.1]),
            Capsule([0.0, -0.6, -0.3], [0.2, -0.6, 0.5], 0.15),
        ],
        stay_inside=[Box([0.0, 0.0, 0.0], [1.5, 1.5, 1.5]), HalfSpace([0.0, 0.0, 1.0], 1.0)],
        blend=blend,
        margin=margin,
    )


POINTS = arrays(np.float64, (16, 3), elements=st.floats(-2.0, 2.0, allow_nan=False))


@FAST
@given(X=POINTS, Y=POINTS, t=st.floats(0.0, 5.0))
def test_h_is_1_lipschitz_in_x(X, Y, t):
    safe = mixed_safe_set()
    assert np.all(np.abs(safe.h(X, t) - safe.h(Y, t)) <= np.linalg.norm(X - Y, axis=1) + 1e-9)


@FAST
@given(X=POINTS, t1=st.floats(0.0, 5.0), t2=st.floats(0.0, 5.0))
def test_h_changes_with_time_at_most_at_the_fastest_shape_speed(X, t1, t2):
    safe = mixed_safe_set()
    assert safe.speed == pytest.approx(np.linalg.norm([0.3, -0.2, 0.1]))
    assert np.all(np.abs(safe.h(X, t1) - safe.h(X, t2)) <= safe.speed * abs(t1 - t2) + 1e-9)


def test_avoided_shapes_are_unsafe_inside_and_safe_outside():
    safe = SafeSet(avoid=[Sphere([0.0, 0.0], 1.0)])
    assert safe.h([[0.0, 0.5]])[0] == pytest.approx(-0.5)
    assert safe.h([[0.0, 1.5]])[0] == pytest.approx(0.5)


def test_stay_inside_shapes_are_safe_inside_and_unsafe_outside():
    safe = SafeSet(stay_inside=[Box([0.0, 0.0], [1.0, 1.0])])
    assert safe.h([[0.0, 0.5]])[0] == pytest.approx(0.5)
    assert safe.h([[0.0, 1.5]])[0] == pytest.approx(-0.5)


def test_without_blend_h_is_the_min_of_signed_terms():
    sphere, box = Sphere([0.5, 0.0], 0.2), Box([0.0, 0.0], [1.0, 1.0])
    safe = SafeSet(avoid=[sphere], stay_inside=[box])
    X = np.random.default_rng(0).uniform(-1.5, 1.5, size=(200, 2))
    np.testing.assert_allclose(safe.h(X), np.minimum(sphere(X), -box(X)), rtol=0, atol=1e-15)


def test_blend_folds_terms_with_smin():
    a, b, c = Sphere([0.5, 0.0], 0.2), Sphere([0.0, 0.5], 0.2), Box([0.0, 0.0], [1.0, 1.0])
    safe = SafeSet(avoid=[a, b], stay_inside=[c], blend=0.4)
    X = np.random.default_rng(1).uniform(-1.5, 1.5, size=(200, 2))
    expected = smin(NUMPY, smin(NUMPY, a(X), b(X), 0.4), -c(X), 0.4)
    np.testing.assert_allclose(safe.h(X), expected, rtol=0, atol=1e-15)


def test_margin_is_subtracted_from_h():
    X = np.random.default_rng(2).uniform(-2, 2, size=(100, 3))
    with_margin, without = mixed_safe_set(margin=0.2), mixed_safe_set(margin=0.0)
    np.testing.assert_allclose(with_margin.h(X, 1.0), without.h(X, 1.0) - 0.2, rtol=0, atol=1e-14)


def test_h_is_the_shared_formula_on_the_concatenated_parameters_to_the_bit():
    # h takes each shape's parameters as floats; CasADi and the arms' sets pass the array p
    safe = SafeSet(
        avoid=[
            Sphere([0.5, 0.0, 0.1], 0.2),
            Moving(Box([0.0, 0.3, 0.0], [0.1, 0.2, 0.3], 0.05), [0.1, -0.2, 0.3]),
        ],
        stay_inside=[HalfSpace([0.0, 0.3, 1.0], 0.8), Cylinder([0.0, 0.0, -1.0], [0.0, 0.0, 1.0], 1.5)],
        blend=0.05,
        margin=0.01,
    )
    X = np.random.default_rng(4).uniform(-1.5, 1.5, size=(300, 3))
    t = np.linspace(0.0, 2.0, 300)
    plain = safe._formula(NUMPY, [X[:, i] for i in range(3)], t, safe.params())
    assert safe.h(X, t).tobytes() == plain.tobytes()


def test_h_accepts_one_time_per_point():
    safe = mixed_safe_set()
    X = np.random.default_rng(3).uniform(-2, 2, size=(5, 3))
    t = np.linspace(0, 2, 5)
    one_by_one = [safe.h(x[None], ti)[0] for x, ti in zip(X, t)]
    np.testing.assert_allclose(safe.h(X, t), one_by_one, rtol=0, atol=1e-15)


def test_h_of_a_single_halfspace_returns_one_value_per_point():
    safe = SafeSet(stay_inside=[HalfSpace([0.0, 1.0], 0.0)])
    assert safe.h(np.zeros((4, 2))).shape == (4,)


# ------------------------------------------------------------------ CasADi function


def evaluate(safe, x, t):
    h, dh_dx, dh_dt = safe.casadi_function()(x, t, safe.params())
    return float(h), np.asarray(dh_dx).ravel(), float(dh_dt)


def test_casadi_h_and_gradients_agree_with_numpy_and_finite_differences():
    safe = mixed_safe_set()
    rng = np.random.default_rng(4)
    step = 1e-6
    checked = 0
    for x in rng.uniform(-1.6, 1.6, size=(200, 3)):
        t = rng.uniform(0, 3)
        h, dh_dx, dh_dt = evaluate(safe, x, t)
        assert h == pytest.approx(safe.h(x[None], t)[0], abs=1e-6)
        E = np.eye(3) * step
        fd_x = (safe.h(x + E, t) - safe.h(x - E, t)) / (2 * step)
        fd_t = (safe.h(x[None], t + step)[0] - safe.h(x[None], t - step)[0]) / (2 * step)
        coarse = (safe.h(x + 100 * E, t) - safe.h(x - 100 * E, t)) / (200 * step)
        if not np.allclose(fd_x, coarse, atol=1e-6):
            continue  # within 1e-4 of a kink of h (a max/min switch of a term)
        checked += 1
        np.testing.assert_allclose(dh_dx, fd_x, rtol=0, atol=1e-6)
        assert dh_dt == pytest.approx(fd_t, abs=1e-6)
    assert checked > 150


def test_casadi_dh_dt_of_a_moving_sphere_is_minus_the_approach_speed():
    c, v, r = np.array([0.0, 0.0]), np.array([1.0, 0.5]), 0.3
    safe = SafeSet(avoid=[Moving(Sphere(c, r), v)])
    assert safe.is_time_varying
    for x, t in [([2.0, 0.0], 0.0), ([2.0, 0.0], 1.0), ([-1.0, 1.0], 0.5), ([0.0, 3.0], 2.0)]:
        offset = np.asarray(x) - c - v * t
        h, dh_dx, dh_dt = evaluate(safe, x, t)
        assert h == pytest.approx(np.linalg.norm(offset) - r, abs=1e-7)
        np.testing.assert_allclose(dh_dx, offset / np.linalg.norm(offset), atol=1e-9)
        assert dh_dt == pytest.approx(-offset @ v / np.linalg.norm(offset), abs=1e-9)


def test_casadi_function_is_built_once():
    safe = mixed_safe_set()
    assert safe.casadi_function() is safe.casadi_function()


def test_static_safe_set_has_zero_dh_dt():
    safe = SafeSet(avoid=[Sphere([0.0, 0.0], 1.0)], stay_inside=[Box([0.0, 0.0], [3.0, 3.0])], blend=0.5)
    assert not safe.is_time_varying and safe.speed == 0
    assert evaluate(safe, [1.2, 0.3], 0.7)[2] == 0.0


# ------------------------------------------------------------------ tail lower bound

MOVABLE = [
    Sphere([0.0, 0.0, 0.0], 0.3),
    Box([0.0, 0.0, 0.0], [0.3, 0.2, 0.1]),
    Box([0.0, 0.0, 0.0], [0.3, 0.2, 0.25], rounding=0.1),
    Capsule([0.0, 0.0, 0.0], [0.4, 0.1, 0.0], 0.1),
    Cylinder([0.0, 0.0, 0.0], [0.0, 0.3, 0.3], 0.2),
]


def closest_approach_times(shape, x, t0):
    """Times ``>= t0`` at which the moving shape's bounding-sphere centre passes closest to x."""
    if not isinstance(shape, Moving) or shape.speed == 0:
        return []
    c, _ = shape.shape.bounding_sphere()
    v = shape.velocity
    return [max(t0, float((np.asarray(x) - c) @ v / (v @ v)))]


def assert_tail_lower_bound_holds(safe, center, t0, radius, rng, n_points=400):
    """h over points of the ball around ``center`` and times >= t0 (dense, plus the closest
    approaches of every moving shape) never falls below the claimed bound."""
    bound = safe.tail_lower_bound(center, t0, radius)
    d = safe.dim
    u = rng.normal(size=(n_points, d))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    X = center + u * radius * rng.uniform(0, 1, size=(n_points, 1)) ** (1 / d)
    X[0] = center
    times = [t0 + np.concatenate([np.linspace(0, 10, 200), [1e2, 1e4]])]
    for shape in safe.shapes:
        for x in X:
            times.append(closest_approach_times(shape, x, t0))
    times = np.unique(np.concatenate(times))
    h = np.array([safe.h(X, t) for t in times])
    assert h.min() >= bound - 1e-12, f"h = {h.min():.6g} below the claimed bound {bound:.6g}"
    return bound, h.min()


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    blend=st.floats(0.0, 0.5),
    margin=st.floats(0.0, 0.2),
    radius=st.floats(0.0, 0.5),
)
def test_tail_lower_bound_is_a_lower_bound_of_h_over_the_ball_and_all_future_times(
    seed, blend, margin, radius
):
    rng = np.random.default_rng(seed)
    shapes = [Moving(MOVABLE[i], rng.normal(size=3)) for i in rng.permutation(len(MOVABLE))[:2]]
    safe = SafeSet(
        avoid=shapes + [Sphere(rng.uniform(-1, 1, 3), 0.2)],
        stay_inside=[Box([0.0, 0.0, 0.0], [3.0, 3.0, 3.0])],
        blend=blend,
        margin=margin,
    )
    assert_tail_lower_bound_holds(safe, rng.uniform(-1, 1, 3), rng.uniform(0, 2), radius, rng)


@pytest.mark.parametrize("moving_inside", [False, True])
def test_tail_lower_bounds_of_many_balls_at_once_are_each_balls_own(moving_inside):
    rng = np.random.default_rng(3)
    inside = Box([0.0, 0.0, 0.0], [3.0, 3.0, 3.0])
    safe = SafeSet(
        avoid=[Moving(MOVABLE[0], [1.0, -0.5, 0.2]), Sphere([0.4, 0.1, -0.3], 0.2), MOVABLE[1]],
        stay_inside=[Moving(inside, [0.01, 0, 0]) if moving_inside else inside],
        blend=0.05,
        margin=0.01,
    )
    centers, radii = rng.uniform(-1, 1, (30, 3)), rng.uniform(0, 0.3, 30)
    each = [safe.tail_lower_bound(c, 0.7, r) for c, r in zip(centers, radii)]
    np.testing.assert_allclose(safe.tail_lower_bound(centers, 0.7, radii), each, rtol=1e-15, atol=1e-15)
    assert np.all(np.isinf(each)) == moving_inside


def test_tail_lower_bound_is_tight_for_a_static_sphere():
    safe = SafeSet(avoid=[Sphere([0.0, 0.0], 1.0)], margin=0.1)
    assert safe.tail_lower_bound(np.array([3.0, 0.0]), 0.0, 0.5) == pytest.approx(3.0 - 1.0 - 0.1 - 0.5)


@pytest.mark.parametrize("n_spheres", [2, 3])
def test_tail_lower_bound_allows_for_the_blend_where_terms_are_equal(n_spheres):
    # every sphere at distance 1 from the origin: smin loses the most there
    angles = 2 * np.pi * np.arange(n_spheres) / n_spheres
    spheres = [Sphere(1.5 * np.array([np.cos(a), np.sin(a)]), 0.5) for a in angles]
    safe = SafeSet(avoid=spheres, blend=0.3)
    h = safe.h(np.zeros((1, 2)))[0]
    assert h < 1.0 - 0.3 / 6 + 1e-12
    assert safe.tail_lower_bound(np.zeros(2), 0.0, 0.0) <= h


def test_tail_lower_bound_sees_a_moving_sphere_arriving_later():
    # far now, but it will pass through the ball around the goal
    safe = SafeSet(avoid=[Moving(Sphere([-5.0, 0.0], 0.3), [1.0, 0.0])])
    goal = np.array([0.0, 0.0])
    assert safe.h(goal[None], 0.0)[0] > 4
    assert safe.tail_lower_bound(goal, 0.0, 0.01) < 0


def test_tail_lower_bound_ignores_a_moving_sphere_that_has_passed():
    safe = SafeSet(avoid=[Moving(Sphere([1.0, 0.0], 0.3), [1.0, 0.0])])
    assert safe.tail_lower_bound(np.zeros(2), 0.0, 0.1) == pytest.approx(1.0 - 0.3 - 0.1)


def test_tail_lower_bound_of_a_moving_stay_inside_shape_is_minus_infinity():
    safe = SafeSet(stay_inside=[Moving(Box([0.0, 0.0], [5.0, 5.0]), [0.01, 0.0])])
    assert safe.tail_lower_bound(np.zeros(2), 0.0, 0.01) == -np.inf


# ------------------------------------------------------------------ structure and validation


def test_structure_is_equal_for_sets_that_differ_only_in_parameters():
    a = SafeSet(avoid=[Sphere([0.0, 0.0], 1.0)], stay_inside=[Box([0.0, 0.0], [2.0, 2.0])], blend=0.1)
    b = SafeSet(avoid=[Sphere([1.0, 0.5], 0.3)], stay_inside=[Box([0.2, 0.0], [3.0, 1.0])], blend=0.1)
    c = SafeSet(avoid=[Box([1.0, 0.5], [0.3, 0.3])], stay_inside=[Box([0.2, 0.0], [3.0, 1.0])], blend=0.1)
    d = SafeSet(avoid=[Sphere([1.0, 0.5], 0.3)], stay_inside=[Box([0.2, 0.0], [3.0, 1.0])], blend=0.2)
    assert a.structure() == b.structure()
    assert a.structure() != c.structure() and a.structure() != d.structure()


def test_one_casadi_function_serves_every_set_of_the_same_structure():
    a = SafeSet(avoid=[Sphere([0.0, 0.0], 1.0)], stay_inside=[Box([0.0, 0.0], [2.0, 2.0])], blend=0.1)
    b = SafeSet(avoid=[Sphere([1.0, 0.5], 0.3)], stay_inside=[Box([0.2, 0.0], [3.0, 1.0])], blend=0.1)
    x = np.array([0.4, -0.7])
    assert float(a.casadi_function()(x, 0.0, b.params())[0]) == pytest.approx(b.h(x[None])[0], abs=1e-6)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({}, "at least one shape"),
        ({"avoid": [Sphere([0, 0], 1)], "stay_inside": [Box([0, 0, 0], [1, 1, 1])]}, "same dimension"),
        ({"avoid": [Sphere([0, 0], 1)], "blend": -0.1}, "blend must be >= 0"),
        ({"avoid": [Sphere([0, 0], 1)], "margin": np.nan}, "margin must be >= 0"),
    ],
)
def test_safe_set_rejects_bad_arguments_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SafeSet(**kwargs)


def test_a_safe_set_has_a_readable_repr_and_equality():
    safe = SafeSet(avoid=[Sphere([0.5, 0.0], 0.1)], stay_inside=[Box([0, 0], [1, 1])], blend=0.01)
    assert repr(safe) == (
        "SafeSet(avoid=[Sphere(center=[0.5, 0.0], radius=0.1)], stay_inside=[Box("
        "center=[0.0, 0.0], half_extents=[1.0, 1.0], rounding=0.0)], blend=0.01, margin=0.0)"
    )
    assert eval(repr(safe)) == safe
    assert safe != SafeSet(avoid=[Sphere([0.5, 0.0], 0.1)], stay_inside=[Box([0, 0], [1, 1])])


@pytest.mark.parametrize("shape", [(1, 1), (7, 3), (70, 47), (300, 9), (40, 300)])
def test_running_min_is_the_rows_minima_one_by_one_with_a_nan_carried_forward(shape):
    V = np.random.default_rng(shape[0]).normal(size=shape)
    V[np.random.default_rng(1).random(shape) < 0.01] = np.nan
    expected = V.copy()
    for r in range(1, len(V)):
        expected[r] = np.minimum(expected[r - 1], V[r])
    assert np.array_equal(running_min(V), expected, equal_nan=True)
