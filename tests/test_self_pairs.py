"""Specification of cdmp.self_pairs: the links' balls bound every self pair's term from below, and
the pairs left out (of h's fold, of the terms near a motion) are exactly those that cannot matter."""

import numpy as np
import pytest
from toy_robot import toy_arm7

from cdmp import SafeSet, Sphere
from cdmp.joint_safe_set import JointSafeSet
from cdmp.self_pairs import SelfPairs
from cdmp.shapes import NUMPY


@pytest.fixture(scope="module", params=["toy7", "kinova_gen3", "panda"])
def arm(request):
    if request.param == "toy7":
        return toy_arm7()
    pytest.importorskip("mujoco")
    pytest.importorskip("trimesh")
    from cdmp.robots import load_robot

    return load_robot(request.param, tool=[0, 0, 0.1])


def poses(arm, n, seed=0):
    lo, hi = np.maximum(arm.lower, -np.pi), np.minimum(arm.upper, np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, (n, len(lo)))


def test_a_link_pairs_bound_is_below_the_term_of_every_one_of_its_sphere_pairs(arm):
    Q = poses(arm, 300)
    pairs = SelfPairs(
        arm.self_pairs, arm.radii, arm.pair_speed_bound, arm.sphere_link, arm.cover_and_tool(Q[:1])[0][..., 0]
    )
    xyz = list(arm.cover_and_tool(Q)[0])
    bound = pairs._link_bound(xyz)[pairs._group]
    values = pairs.values(xyz)
    assert np.all(bound <= values + 1e-12)
    assert np.any(bound > values - 0.05)  # and not vacuous: within 5 cm of some pair's term


@pytest.mark.parametrize("reach", [-1.0, 0.0, 0.02, 0.05, 0.3])
def test_the_terms_near_a_motion_are_every_term_below_the_reach_and_only_those(arm, reach):
    """As found by evaluating every term at every pose."""
    Q = poses(arm, 120, seed=1)
    tip = arm.cover_and_tool(Q[:1])[0][:, -1, 0]
    safe = JointSafeSet(arm, world=SafeSet(avoid=[Sphere(tip + [0.1, 0, 0], 0.05)]), joint_margin=0.01)
    T = safe._terms(NUMPY, Q, 0.0, safe.params(), bounded=False)
    n_lim, m = len(safe._limits), len(arm.radii)
    low = T[n_lim : n_lim + m + len(arm.self_pairs)].min(axis=1)
    spheres, pairs = safe.terms_near(Q, 0.0, reach)
    if (low < reach).any():
        assert np.array_equal(spheres, np.flatnonzero(low[:m] < reach))
        assert np.array_equal(pairs, np.flatnonzero(low[m:] < reach))
    else:  # none near: the closest term alone
        k = int(np.argmin(low))
        assert (spheres.tolist(), pairs.tolist()) == (([k], []) if k < m else ([], [k - m]))


def test_with_nothing_near_the_closest_self_pair_is_the_term_kept():
    arm = toy_arm7()
    safe = JointSafeSet(arm, joint_margin=0.01)
    Q = poses(arm, 40, seed=2)
    xyz = list(arm.cover_and_tool(Q)[0])
    closest = int(np.argmin(safe._self.values(xyz).min(axis=1)))
    assert [a.tolist() for a in safe.terms_near(Q, 0.0, -1.0)] == [[], [closest]]
