"""Specification of cdmp.screen: the Lipschitz screening shared by the certificate and the exact
solver's dense checks. Its bounds are lower bounds, and wherever ``h`` is below the level it is
evaluated, so that it agrees there with ``h`` evaluated at every sample."""

import numpy as np
import pytest
from toy_robot import toy_arm

from cdmp import Moving, SafeSet, Sphere
from cdmp.joint_safe_set import JointSafeSet
from cdmp.screen import STRIDE, first_stride, screen


def _wiggle(n=3001, d=2, seed=0):
    """A smooth random path (n, d) over t in [0, 3]."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 3.0, n)
    freqs = rng.uniform(0.2, 3.0, (4, d))
    y = sum(rng.normal(0, 0.3, d) * np.sin(np.outer(t, f) + rng.uniform(0, 6, d)) for f in freqs)
    return t, y


SCENES = [
    SafeSet(avoid=[Sphere([0.1, 0.0], 0.2), Sphere([-0.3, 0.2], 0.15)], blend=0.05),
    SafeSet(avoid=[Moving(Sphere([0.0, -1.0], 0.2), [0.0, 0.7])]),
]


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("safe", SCENES)
def test_bounds_are_below_h_and_h_below_the_level_is_evaluated_exactly(safe, seed):
    t, y = _wiggle(seed=seed)
    h = safe.h(y, t)
    level = float(np.quantile(h, 0.2))
    s = screen(safe.h, y, t, safe.lipschitz, safe.speed, level=level)
    assert np.all(s.lower <= h + 1e-12)
    below = h < level
    assert below.any() and np.all(s.evaluated[below])
    np.testing.assert_array_equal(s.lower[below], h[below])
    assert np.all(s.lower[~s.evaluated] >= level)
    assert s.evaluated.sum() < len(t)  # it screens: not every sample is evaluated


def test_the_violated_points_are_those_of_h_evaluated_everywhere_for_a_joint_space_set():
    arm = toy_arm()
    safe = JointSafeSet(arm, world=SafeSet(avoid=[Sphere([0.6, 0.0, 0.3], 0.05)]), blend=0.01)
    t = np.linspace(0.0, 3.0, 3001)
    q = np.stack([np.sin(t) - 0.2, -0.3 + 0.1 * np.cos(2 * t), 0.8 + 0.2 * np.sin(3 * t)], axis=1)
    h = safe.h(q, t)
    level = 0.01
    s = screen(safe.h, q, t, safe.lipschitz, safe.speed, level=level, stride=first_stride(safe))
    assert first_stride(safe) == STRIDE and (h < level).any()
    np.testing.assert_array_equal(s.lower < level, h < level)
    np.testing.assert_array_equal(s.lower[h < level], h[h < level])
    assert np.all(s.lower <= h + 1e-12) and s.evaluated.sum() < len(t) / 2


def test_a_slack_is_taken_off_every_bound_and_an_evaluated_sample_keeps_its_own():
    safe = SCENES[0]
    t, y = _wiggle(seed=1)
    slack = np.full(len(t), 0.01)
    s = screen(safe.h, y, t, safe.lipschitz, safe.speed, slack=slack)
    h = safe.h(y, t)
    assert np.all(s.lower <= h - slack + 1e-12)
    np.testing.assert_allclose(s.lower[s.evaluated], h[s.evaluated] - 0.01, atol=1e-15)
    assert np.all(s.lower[~s.evaluated] >= 0)


def test_only_the_samples_asked_for_are_screened():
    safe = SCENES[0]
    t, y = _wiggle(seed=2)
    todo = np.zeros(len(t), dtype=bool)
    todo[1000:1100] = True
    s = screen(safe.h, y, t, safe.lipschitz, safe.speed, level=np.inf, todo=todo)
    assert np.all(s.evaluated[todo]) and not s.evaluated[: 1000 - STRIDE].any()
    assert not s.evaluated[1100 + STRIDE + 1 :].any()


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # inf - inf, on purpose
def test_a_motion_with_non_finite_samples_is_never_passed_over():
    """A Lipschitz h cannot be NaN alone; an overflowing motion makes it so, and its bound too."""
    safe = SCENES[0]
    t, y = _wiggle(seed=3)
    y[1234:1240] = np.inf
    s = screen(safe.h, y, t, safe.lipschitz, safe.speed)
    assert np.all(s.evaluated[1234:1240]) and not np.isfinite(s.lower[1234:1240]).any()
