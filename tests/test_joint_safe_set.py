"""Specification of cdmp.joint_safe_set and of the joint-space certificate, on toy arms
(tests/toy_robot.py). Every certified motion is re-checked densely by an independent forward
kinematics (scipy rotations) with exact sphere distances, none of the safe set's code."""

import casadi as ca
import numpy as np
import pytest
from conftest import min_jerk_demo
from scipy.spatial.transform import Rotation
from toy_robot import ToyArm, toy_arm, toy_arm7

from cdmp import DMP, Moving, Problem, SafeSet, Sphere, certify, solve
from cdmp.baselines import rollout_cbf_filter
from cdmp.joint_safe_set import JointSafeSet
from cdmp.safe_set import smin
from cdmp.shapes import CASADI, NUMPY
from cdmp.solvers.exact import Planner, _nlp

OBSTACLE = Sphere([0.6, 0.0, 0.3], 0.05)
"""In the way of the forearm when the toy arm sweeps its yaw at q2 = -0.3, q3 = 0.8."""
MARGIN = 0.005
JOINT_MARGIN = 0.05


def independent_centers(arm, Q):
    """Sphere centres (n, m, 3) of ``arm`` at joint vectors ``Q`` (n, n_joints), by composing
    scipy rotations (not the arm's own formula)."""
    axes = {"y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
    R, o = Rotation.identity(len(Q)), np.zeros((len(Q), 3))
    frames = [(o, R)]
    for j, (offset, axis) in enumerate(zip(arm.offsets, arm.axes)):
        o = o + R.apply(offset)
        R = R * Rotation.from_rotvec(np.outer(Q[:, j], axes[axis]))
        frames.append((o, R))
    return np.stack(
        [frames[k][0] + frames[k][1].apply(c) for k, c in zip(arm.sphere_link, arm.local)], axis=1
    )


def clearances(arm, Q, obstacles=(OBSTACLE,)):
    """Smallest exact clearance of the sphere cover from the obstacle spheres, between the self
    pairs, and of the joints from their limits; each shape (n,)."""
    C = independent_centers(arm, Q)
    world = np.full(len(Q), np.inf)
    for ob in obstacles:
        gap = np.linalg.norm(C - ob.center, axis=2) - ob.radius - arm.radii
        world = np.minimum(world, gap.min(axis=1))
    i, j = arm.self_pairs.T
    own = (np.linalg.norm(C[:, i] - C[:, j], axis=2) - arm.radii[i] - arm.radii[j]).min(axis=1)
    limits = np.minimum(Q - arm.lower, arm.upper - Q).min(axis=1)
    return world, own, limits


def dense_motion(result, per_tau=20000):
    """The executed joint motion on a grid 20 times denser than the certificate's; (n, n_joints)."""
    dmp = result.dmp
    return dmp.rollout(3 * dmp.tau, per_tau)[1]


def joint_dmp(start, goal, lift=0.0, duration=1.0):
    return DMP(n_basis=20).fit(*min_jerk_demo(start, goal, duration=duration, lift=lift))


@pytest.fixture(scope="module")
def sweep():
    """The toy arm sweeps its yaw from -1 to 1 rad: the nominal forearm passes through OBSTACLE."""
    arm = toy_arm()
    safe = JointSafeSet(
        arm, world=SafeSet(avoid=[OBSTACLE], margin=MARGIN), joint_margin=JOINT_MARGIN, blend=0.01
    )
    return arm, safe, Problem(joint_dmp([-1.0, -0.3, 0.8], [1.0, -0.3, 0.8]), safe)


# ------------------------------------------------------------------ the function h


def test_numpy_and_casadi_agree_and_the_gradient_is_exact(sweep):
    _, safe, _ = sweep
    Q = np.random.default_rng(1).uniform(-1.5, 1.5, (20, 3))
    f = safe.casadi_function()
    for q in Q:
        h, g, _ = (np.asarray(v).ravel() for v in f(q, 0.0, safe.params()))
        assert h[0] == pytest.approx(safe.h(q[None], 0.0)[0], abs=1e-6)
        e = 1e-6
        fd = [(safe.h(q + e * u, 0.0)[0] - safe.h(q - e * u, 0.0)[0]) / (2 * e) for u in np.eye(3)]
        np.testing.assert_allclose(g, fd, atol=1e-5)


def test_h_is_the_smooth_min_of_joint_world_and_self_terms_without_blend(sweep):
    arm = sweep[0]
    safe = JointSafeSet(arm, world=SafeSet(avoid=[OBSTACLE]), joint_margin=JOINT_MARGIN)
    Q = np.random.default_rng(2).uniform(-2, 2, (50, 3))
    world, own, _ = clearances(arm, Q)
    limits = np.minimum(Q - arm.lower - JOINT_MARGIN, arm.upper - JOINT_MARGIN - Q).min(axis=1)
    np.testing.assert_allclose(safe.h(Q), np.minimum(np.minimum(world, own), limits), atol=1e-12)


def test_every_sphere_speed_bound_holds_for_the_toy_arms():
    for arm in (toy_arm(), toy_arm7()):
        q = ca.SX.sym("q", len(arm.lower))
        J = ca.Function("J", [q], [ca.jacobian(ca.vec(arm.centers(CASADI, q).T), q)])
        for sample in np.random.default_rng(3).uniform(-np.pi, np.pi, (200, len(arm.lower))):
            norms = np.linalg.norm(np.asarray(J(sample)).reshape(-1, 3, len(arm.lower)), ord=2, axis=(1, 2))
            assert np.all(norms <= arm.center_speed_bound + 1e-12)


def test_h_changes_no_faster_than_its_lipschitz_constant_which_exceeds_one():
    arm = toy_arm7()
    stretched = np.array([0.0, np.pi / 2, 0, 0, 0, 0, 0])  # horizontal, its tip at (0.9, 0, 0.28)
    above_tip = Sphere([0.9, 0.0, 0.28 + 0.2], 0.1)
    safe = JointSafeSet(arm, world=SafeSet(avoid=[above_tip]), self_collision=False)
    gradient = safe.casadi_function().map(2001)
    Q = np.vstack([stretched, np.random.default_rng(4).uniform(-2, 2, (2000, 7))])
    norms = np.linalg.norm(np.asarray(gradient(Q.T, 0.0, safe.params())[1]), axis=0)
    assert norms.max() <= safe.lipschitz
    # lifting the tip takes three pitch joints at once: h grows faster than 1 per radian
    assert norms[0] > 1.04


def test_the_tail_bound_is_below_h_everywhere_in_its_ball(sweep):
    _, safe, _ = sweep
    rng = np.random.default_rng(5)
    for center in ([1.0, -0.3, 0.8], [0.3, -0.3, 0.5]):
        radius = 0.05
        u = rng.normal(size=(3000, 3))
        Q = np.asarray(center) + radius * u / np.linalg.norm(u, axis=1)[:, None] * rng.uniform(
            0, 1, (3000, 1)
        )
        assert safe.tail_lower_bound(center, 3.0, radius) <= safe.h(Q, 3.0).min()


def test_with_a_moving_obstacle_h_moves_at_its_speed_and_the_tail_bound_holds_for_all_later_times():
    arm = toy_arm()
    ball = Moving(Sphere([0.9, 0.0, 0.3], 0.05), [-0.1, 0.0, 0.0])  # coming at the arm
    safe = JointSafeSet(arm, world=SafeSet(avoid=[ball]), blend=0.01)
    assert safe.speed == pytest.approx(0.1) and safe.is_time_varying
    center, radius, t0 = np.array([0.0, -0.3, 0.8]), 0.05, 1.0
    rng = np.random.default_rng(6)
    u = rng.normal(size=(4000, 3))
    Q = center + radius * u / np.linalg.norm(u, axis=1)[:, None] * rng.uniform(0, 1, (4000, 1))
    t = t0 + rng.uniform(0, 10, 4000)  # the ball passes through the arm's reach on the way
    h = safe.h(Q, t)
    assert h.min() < 0.2  # the obstacle does come close
    assert safe.tail_lower_bound(center, t0, radius) <= h.min()


def test_the_tightening_is_in_metres_of_clearance_and_the_motion_scale_in_radians(sweep):
    _, safe, problem = sweep
    _, _, qd, _ = problem.dmp.rollout(3.0, 200)
    assert problem.scale == pytest.approx(2.0, rel=1e-3)  # the yaw joint sweeps 2 rad
    assert problem.h_scale == pytest.approx(safe.sphere_lipschitz * problem.scale)
    # 3 times what h can fall between certificate samples at twice the nominal joint speed (the
    # default is that bound itself here, so it is compared to within rounding)
    bound = 3 * 2 * safe.sphere_lipschitz * np.linalg.norm(qd, axis=1).max() / 4000
    assert problem.delta >= bound * (1 - 1e-12)


def test_a_joint_margin_that_leaves_no_room_is_refused():
    with pytest.raises(ValueError, match="joint_margin leaves no room in the limits of joint 2"):
        JointSafeSet(toy_arm(), joint_margin=[0.1, 2.0, 0.1])
    with pytest.raises(ValueError, match="world must be a 3-D safe set"):
        JointSafeSet(toy_arm(), world=SafeSet(avoid=[Sphere([0.5, 0.0], 0.1)]))


def test_a_continuous_joint_turns_freely_and_h_its_gradient_and_bounds_stay_finite():
    # the toy arm with an unlimited yaw, as the Gen3's continuous joints are (+-inf in the model)
    arm = toy_arm()
    arm.lower, arm.upper = np.array([-np.inf, -2.9, -2.9]), np.array([np.inf, 2.9, 2.9])
    safe = JointSafeSet(arm, world=SafeSet(avoid=[OBSTACLE]), joint_margin=JOINT_MARGIN, blend=0.01)
    far = np.array([[40.0, -0.3, 0.8], [-40.0, -0.3, 0.8]])  # yaw many turns away: not a limit
    assert np.all(np.isfinite(safe.h(far))) and safe.h(far).min() > 0
    h, g, _ = (np.asarray(v).ravel() for v in safe.casadi_function()(far[0], 0.0, safe.params()))
    assert np.isfinite(h).all() and np.isfinite(g).all()
    assert np.isfinite(safe.lipschitz) and np.isfinite(safe.tail_lower_bound(far[0], 0.0, 0.1))
    # only the pitches' limits bind: at q2 = 2.9 - margin h is 0 whatever the yaw
    edge = np.array([[25.0, 2.9 - JOINT_MARGIN, 0.8]])
    assert safe.h(edge)[0] == pytest.approx(0.0, abs=1e-12)


def test_a_joint_safe_set_that_constrains_nothing_is_refused():
    arm = toy_arm()
    arm.lower, arm.upper = np.full(3, -np.inf), np.full(3, np.inf)
    with pytest.raises(ValueError, match="constrains nothing"):
        JointSafeSet(arm, self_collision=False)


# ------------------------------------------------------------------ plans, certified and re-checked


@pytest.mark.parametrize("method", ["exact", "collocation"])
def test_the_toy_arm_goes_around_an_obstacle_and_a_dense_independent_check_agrees(sweep, method):
    arm, safe, problem = sweep
    nominal = problem.dmp.rollout(3.0, 20000)[1]
    assert clearances(arm, nominal)[0].min() < -0.05  # the nominal forearm hits the obstacle
    result = solve(problem, method=method)
    assert result.certified, result.message
    assert result.certificate.lipschitz == pytest.approx(safe.lipschitz)
    assert f"{safe.lipschitz:.4g}-Lipschitz" in result.certificate.between_samples
    world, own, limits = clearances(arm, dense_motion(result))
    assert world.min() >= MARGIN and own.min() >= MARGIN and limits.min() >= JOINT_MARGIN


def test_a_nominal_motion_beyond_a_joint_limit_is_held_inside_it():
    arm = toy_arm()
    safe = JointSafeSet(arm, joint_margin=JOINT_MARGIN)  # self collision only: it does not bind
    problem = Problem(joint_dmp([-0.5, -0.3, 1.0], [0.5, -0.3, 1.0], lift=2.2), safe)
    nominal = problem.dmp.rollout(3.0, 20000)[1]
    assert nominal[:, 2].max() > arm.upper[2] + 0.2
    result = solve(problem)
    assert result.certified, result.message
    q = dense_motion(result)
    _, own, limits = clearances(arm, q, obstacles=())
    assert limits.min() >= JOINT_MARGIN and own.min() > 0.03
    # the limit is what bound the motion: it goes up to it
    assert q[:, 2].max() > arm.upper[2] - JOINT_MARGIN - 0.02


def test_a_nominal_motion_that_folds_the_forearm_into_the_column_is_kept_clear_of_it():
    arm = toy_arm()
    safe = JointSafeSet(arm, joint_margin=JOINT_MARGIN, margin=MARGIN)
    problem = Problem(joint_dmp([-0.5, 0.5, 1.5], [0.5, 0.5, 1.5], lift=1.3), safe)
    nominal = problem.dmp.rollout(3.0, 20000)[1]
    assert clearances(arm, nominal, obstacles=())[1].min() < -0.01
    assert nominal[:, 2].max() < arm.upper[2] - JOINT_MARGIN  # the joint limits do not bind
    result = solve(problem)
    assert result.certified, result.message
    _, own, limits = clearances(arm, dense_motion(result), obstacles=())
    assert own.min() >= MARGIN and limits.min() >= JOINT_MARGIN


def test_a_replan_after_the_obstacle_moves_is_certified(sweep):
    arm, _, problem = sweep
    planner = Planner(problem)
    assert planner.solve().certified
    moved = Sphere(OBSTACLE.center + [0.0, 0.05, 0.0], OBSTACLE.radius)
    again = planner.solve(
        safe_set=JointSafeSet(
            arm, world=SafeSet(avoid=[moved], margin=MARGIN), joint_margin=JOINT_MARGIN, blend=0.01
        )
    )
    assert again.certified, again.message
    assert clearances(arm, dense_motion(again), obstacles=(moved,))[0].min() >= MARGIN


# ------------------------------------------------------------------ the Lipschitz constant in the proof


def crank_arm():
    """A 6 m crank swung about z carrying a small joint (about y) at its end; a self pair of a
    sphere above the crank's end and one 0.2 m out on the small link. Their distance depends on
    the small joint only and changes at most 0.2 m per radian of it (the crank's own sweep moves
    both spheres alike), against 12.2 of their speed bounds' sum: its ``pair_speed_bound``."""
    arm = ToyArm(
        "crank",
        offsets=[[0, 0, 0], [6.0, 0, 0]],
        axes=["z", "y"],
        spheres=[(1, [6.0, 0, 0.35], 0.07), (2, [0.2, 0, 0], 0.07)],
        tool=(2, [0.2, 0, 0]),
        self_pairs=[(1, 2)],
        lower=[-np.inf, -np.inf],
        upper=[np.inf, np.inf],
    )
    arm.pair_speed_bound = np.array([0.2])
    return arm


class ClaimsSpheres(JointSafeSet):
    """The same safe set, proving with the looser constant of the spheres' speeds."""

    @property
    def lipschitz(self):
        return self.sphere_lipschitz


def test_a_motion_that_only_the_self_pairs_tighter_constant_proves_is_certified():
    # 16 rad of the crank in a second with the small link held up (-90 degrees): 10 mm between
    # the pair all along; what the crank's sweep may change of it between samples is within
    # that at the bound of 1 (the joint limits'), but not at the spheres' 12.2, even on the
    # certificate's finest grid
    arm, held = crank_arm(), -np.pi / 2
    dmp = joint_dmp([0.0, held], [16.0, held])
    safe = JointSafeSet(arm)
    assert safe.lipschitz == pytest.approx(1.0) and safe.sphere_lipschitz > 12
    cert = certify(dmp, safe)
    assert cert.certified and cert.refinements == 0 and cert.min_h == pytest.approx(0.01)
    assert cert.lipschitz == pytest.approx(safe.lipschitz)
    assert not certify(dmp, ClaimsSpheres(arm)).certified


class ClaimsOne(JointSafeSet):
    """The same safe set, wrongly claiming h to be 1-Lipschitz in q."""

    lipschitz = 1.0


def test_a_thin_obstacle_between_samples_is_not_certified_because_h_is_not_1_lipschitz_in_q():
    # a 2 m arm swung 1 rad in 0.2 s: its tip sphere moves up to 1.9 mm between two certificate
    # samples, and a 0.1 mm ball sits where it passes half-way between two of them
    arm = ToyArm(
        "long",
        offsets=[[0, 0, 0], [0, 0, 0]],
        axes=["z", "y"],
        spheres=[(2, [2.0, 0, 0], 1e-4)],
        tool=(2, [2.0, 0, 0]),
        self_pairs=[],
        lower=[-3, -3],
        upper=[3, 3],
    )
    dmp = joint_dmp([0.0, 0.0], [1.0, 0.0], duration=0.2)
    dt = certify(dmp, JointSafeSet(arm)).dt  # the certificate's sample spacing
    t, q = dmp.rollout(3 * dmp.tau, int(round(2 * dmp.tau / dt)))[:2]
    k = 2 * int(round(0.5 * dmp.tau / dt)) + 1  # half-way between two samples, at the fastest
    tip = independent_centers(arm, q[k : k + 1])[0, 0]
    thin = SafeSet(avoid=[Sphere(tip, 1e-4)])
    safe = JointSafeSet(arm, world=thin)
    assert safe.lipschitz == pytest.approx(np.sqrt(8))
    assert safe.h(q[k : k + 1], t[k])[0] < 0  # the motion truly passes through the ball

    assert safe.h(q[::2], t[::2]).min() > 0  # no sample of the certificate's grid sees it
    cert = certify(dmp, safe)
    assert not cert.certified and cert.refinements > 0
    # the stretch is not proved, and the grid of half the step over it finds the crossing
    assert cert.min_h < 0 and "leaves the safe set" in cert.reason and cert.t_min == pytest.approx(t[k])
    # had the proof taken h to be 1-Lipschitz in q, as a Cartesian h is, it would have certified
    wrong = certify(dmp, ClaimsOne(arm, world=thin))
    assert wrong.certified


def test_the_cbf_qp_filter_baseline_works_in_joint_space_on_the_same_sphere_model(sweep):
    arm, safe, problem = sweep
    out = rollout_cbf_filter(problem.dmp, safe, gamma=problem.gamma)
    assert out.interventions > 0 and not out.ever_infeasible
    assert safe.h(out.y, out.t).min() >= 0
    world, own, limits = clearances(arm, out.y)
    assert world.min() >= MARGIN and own.min() >= MARGIN and limits.min() >= JOINT_MARGIN
    assert np.linalg.norm(out.y[-1] - problem.dmp.goal) < 1e-3


# ------------------------------------------------------------------ the solver's terms and the certificate's


def plain_fold(safe, Q, t=0.0):
    """``h`` folded term by term over every term, exactly (no term skipped anywhere)."""
    T = safe._terms(NUMPY, Q, t, safe.params(), bounded=False)
    h = T[0]
    for v in T[1:]:
        h = smin(NUMPY, h, v, safe.blend)
    return h - safe.margin


@pytest.mark.parametrize("blend", [0.0, 0.01, 0.2])
def test_h_in_numpy_is_the_fold_of_every_term_to_the_last_bit(blend):
    arm = toy_arm7()
    q0 = np.array([-1.0, 0.8, 0.0, 0.8, 0.0, 0.5, 0.0])
    tip = arm.centers(NUMPY, q0[None])[0, -1]
    safe = JointSafeSet(
        arm,
        world=SafeSet(avoid=[Sphere(tip + [0, 0.2, 0], 0.06)]),
        joint_margin=0.05,
        blend=blend,
        margin=0.005,
    )
    motion = joint_dmp(q0, q0 + [2.0, 0, 0, 0, 0, 0, 0]).rollout(3.0, 1000)[1]
    poses = np.random.default_rng(4).uniform(arm.lower, arm.upper, (500, 7))
    for Q in (motion, poses, motion[:1], motion[:9]):
        assert np.array_equal(safe.h(Q), plain_fold(safe, Q))


def test_the_nlp_imposes_the_terms_near_the_nominal_motion_only(sweep):
    arm, safe, problem = sweep
    planner = Planner(problem)
    spheres, pairs = planner._nlps.kept
    assert 0 < len(spheres) < len(arm.radii) and len(pairs) < len(arm.self_pairs)
    f, full = safe.casadi_function((spheres, pairs)), safe.casadi_function()
    assert f.n_instructions() < full.n_instructions()
    # leaving terms out only raises h: an optimistic model, never the judge
    for q in np.random.default_rng(5).uniform(-1.5, 1.5, (50, 3)):
        assert float(f(q, 0.0, safe.params())[0]) >= float(full(q, 0.0, safe.params())[0]) - 1e-12


def test_a_motion_that_breaks_a_term_the_solver_left_out_is_not_certified(sweep):
    arm, safe, problem = sweep
    t, q = problem.dmp.rollout(3.0, 2000)[:2]
    only_pairs = safe.casadi_function(([], np.arange(len(arm.self_pairs))))  # no world sphere
    assert min(float(only_pairs(qk, tk, safe.params())[0]) for qk, tk in zip(q[::20], t[::20])) > 0
    cert = certify(problem.dmp, safe, problem.t_end, goal_tolerance=problem.goal_tol)
    assert not cert.certified and "leaves the safe set" in cert.reason


def test_a_plan_whose_nlp_never_sees_the_obstacle_is_not_certified(sweep, monkeypatch):
    _, safe, problem = sweep
    monkeypatch.setattr(JointSafeSet, "terms_near", lambda self, X, t, reach: ([], []))  # no sphere, no pair
    result = solve(problem, max_starts=2)
    assert not result.certified
    assert clearances(sweep[0], dense_motion(result))[0].min() < 0  # its motion does hit the obstacle


def test_terms_that_a_solution_brings_near_are_imposed_and_the_plan_is_certified(sweep, monkeypatch):
    arm, safe, problem = sweep
    reach = _nlp.TERM_REACH
    monkeypatch.setattr(_nlp, "TERM_REACH", -0.02)  # at first only the spheres 2 cm deep in the obstacle
    planner = Planner(problem)
    monkeypatch.setattr(_nlp, "TERM_REACH", reach)  # then those a solution brings within 5 cm
    first = planner._nlps.kept[0].copy()
    result = planner.solve()
    assert result.certified, result.message
    assert set(first) < set(planner._nlps.kept[0])
    world, own, limits = clearances(arm, dense_motion(result))
    assert world.min() >= MARGIN and own.min() >= MARGIN and limits.min() >= JOINT_MARGIN
