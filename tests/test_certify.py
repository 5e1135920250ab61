"""Specification of cdmp.certify: the only judge of safety. Each test builds a motion whose truth
is known by construction (or by an independent integration) and checks the verdict; a false
``certified: True`` is the worst possible bug."""

from pathlib import Path

import numpy as np
import pytest
from conftest import min_jerk_demo, reference_motion
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from toy_robot import toy_arm

import cdmp
from cdmp import DMP, Box, Moving, SafeSet, Sphere, certify, solve
from cdmp.certify import _largest_norm, _lyapunov
from cdmp.dmp import _system_matrix
from cdmp.joint_safe_set import JointSafeSet
from cdmp.scenario import load_scenario

EXPERIMENTS = Path(cdmp.__file__).parent / "experiments"

FAR_AWAY = SafeSet(avoid=[Sphere([5.0, 5.0], 0.1)])


@pytest.fixture(scope="module")
def lifted_dmp():
    """From (0, 0) to (1, 0) in tau = 1 s, lifted to y = 0.3 at mid-motion."""
    return DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=1.0, n=201, lift=0.3))


@pytest.fixture(scope="module")
def fast_dmp():
    """Straight along the x axis from 0 to 1 in tau = 0.1 s: up to 18.75 m/s, so consecutive
    certificate samples (tau / 2000 apart) are up to 0.94 mm apart."""
    return DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=0.1, n=201))


# ------------------------------------------------------------------ verdicts on clear cases


def test_a_clearly_safe_motion_is_certified(lifted_dmp):
    cert = certify(lifted_dmp, FAR_AWAY)
    t, y, yd, _ = cert.motion
    assert cert.certified, cert.reason
    assert cert.reason.startswith("proved")
    assert 0 < cert.lower_bound <= cert.min_h and cert.tail_lower_bound >= 0
    assert cert.goal_error < 1e-5
    assert cert.n_samples == 6001 and cert.dt == pytest.approx(lifted_dmp.tau / 2000)
    assert len(t) == 3001 and y.shape == yd.shape == (3001, 2)  # returned at half density


def test_a_motion_through_a_sphere_is_not_certified_and_the_reason_names_min_h_and_time(lifted_dmp):
    sphere = Sphere([0.5, 0.3], 0.1)  # on the lifted path at mid-motion
    cert = certify(lifted_dmp, SafeSet(avoid=[sphere]))
    assert not cert.certified
    assert cert.min_h < 0 and sphere(cert.y_min)[0] == pytest.approx(cert.min_h)
    assert 0.3 < cert.t_min < 0.7
    assert f"h = {cert.min_h:.4g}" in cert.reason and f"t = {cert.t_min:.4g} s" in cert.reason


def test_leaving_a_stay_inside_box_is_not_certified(lifted_dmp):
    low_ceiling = Box([0.5, 0.1], [0.7, 0.15])  # y <= 0.25, the motion lifts to 0.3
    cert = certify(lifted_dmp, SafeSet(stay_inside=[low_ceiling]))
    assert not cert.certified and "leaves the safe set" in cert.reason
    assert cert.y_min[1] > 0.25


def test_staying_inside_a_box_is_certified(lifted_dmp):
    cert = certify(lifted_dmp, SafeSet(stay_inside=[Box([0.5, 0.1], [0.7, 0.3])]))
    assert cert.certified, cert.reason


def test_a_motion_that_has_not_reached_its_goal_by_t_end_is_not_certified(lifted_dmp):
    slow_phase = DMP(alpha_s=1.0).fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], n=201, lift=0.3))
    cert = certify(slow_phase, FAR_AWAY, goal_tolerance=1e-6)
    assert cert.goal_error > 1e-6
    assert not cert.certified and "from the goal" in cert.reason


@pytest.mark.parametrize("tau, t_end", [(0.1, None), (0.7, None), (1.0, 3.0005), (1.7, 5.5)])
def test_certificate_runs_for_any_tau_and_t_end(tau, t_end):
    """Regression: t_end / tau * samples_per_tau just above an integer once gave the fine grid one
    step more than twice the coarse one, and the error estimate failed to broadcast."""
    dmp = DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=tau, n=201, lift=0.3))
    cert = certify(dmp, FAR_AWAY, t_end=t_end)
    t = cert.motion.t
    assert cert.certified
    assert cert.t_end >= max(3 * tau, t_end or 0) * (1 - 1e-12) and cert.t_end == pytest.approx(t[-1])
    assert cert.integration_error < 1e-8


def test_t_end_below_3_tau_is_raised_to_3_tau(lifted_dmp):
    cert = certify(lifted_dmp, FAR_AWAY, t_end=1.0)
    assert cert.t_end == pytest.approx(3.0)


@pytest.mark.parametrize("tau", [0.3, 1.0, 1.7])
def test_a_certificate_computes_one_basis_of_its_fine_grid_and_a_new_process_none(tau, tmp_path, monkeypatch):
    """The coarse grid's basis is every other row of the fine one's (halving dt is exact), and the
    sensitivities on both grids are kept on disk."""
    from cdmp import dmp as dmp_module

    def new_process():
        monkeypatch.setattr(dmp_module, "_FEATURES", dmp_module.RecentCache(8))
        monkeypatch.setattr(dmp_module, "_UNIT", dmp_module.RecentCache(8))

    monkeypatch.setenv("CDMP_CACHE", str(tmp_path))
    dmp = DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=tau, n=201, lift=0.3))
    rows = []
    features = dmp_module.forcing_features
    monkeypatch.setattr(dmp_module, "forcing_features", lambda s, *a: rows.append(len(s)) or features(s, *a))
    new_process()
    cert = certify(dmp, FAR_AWAY)
    assert cert.certified and rows == [2 * (cert.n_samples - 1) + 1]
    new_process()
    assert certify(dmp, FAR_AWAY).to_dict() == cert.to_dict() and len(rows) == 1


# ------------------------------------------------------------------ between samples


def test_thin_wall_between_coarse_samples_is_caught_on_the_certificate_grid(fast_dmp):
    t, y, _, _ = fast_dmp.rollout(samples_per_tau=20)
    k = int(np.argmax(np.diff(y[:, 0])))  # widest gap of a coarse sampling, ~9 cm
    wall = Box([0.5 * (y[k, 0] + y[k + 1, 0]), 0.0], [0.01, 0.5])
    safe = SafeSet(avoid=[wall])
    assert safe.h(y).min() > 0.03  # every coarse sample is clear of the wall
    cert = certify(fast_dmp, safe)
    assert not cert.certified and "leaves the safe set" in cert.reason and cert.min_h < 0


def test_thin_wall_between_points_is_not_certified(fast_dmp):
    """A wall of half-thickness 10 um placed midway between two certificate samples 0.94 mm apart:
    no sample of the certificate's grid sees it, so the between-samples bound refuses the stretch,
    and the finer grid over it finds the crossing."""
    t_fine, y_fine, _, _ = fast_dmp.rollout(samples_per_tau=2000)  # the certificate's own grid
    j = int(np.argmax(np.diff(y_fine[:, 0])))
    x_wall = 0.5 * (y_fine[j, 0] + y_fine[j + 1, 0])
    safe = SafeSet(avoid=[Box([x_wall, 0.0], [1e-5, 0.5])])
    assert safe.h(y_fine).min() > 4e-4  # no sample sees the wall ...
    assert np.all(np.abs(y_fine[:, 1]) < 0.5)  # ... yet the motion crosses it
    assert y_fine[j, 0] < x_wall < y_fine[j + 1, 0]
    cert = certify(fast_dmp, safe)
    assert not cert.certified and cert.lower_bound < 0 and cert.refinements > 0
    assert "leaves the safe set" in cert.reason and cert.min_h < 0
    assert t_fine[j] < cert.t_min < t_fine[j + 1]


def test_grazing_closer_than_any_grid_can_prove_is_not_certified_and_says_so(fast_dmp):
    """The motion runs along the x axis at up to 18.75 m/s, 1 um below a sphere: h > 0 at every
    sample of every grid, but even the finest one's samples are farther apart than that."""
    safe = SafeSet(avoid=[Sphere([0.5, 0.1 + 1e-6], 0.1)])
    cert = certify(fast_dmp, safe)
    assert cert.refinements == 3 and cert.min_h > 0
    assert not cert.certified and cert.lower_bound < 0 and "too thin to prove" in cert.reason


@settings(max_examples=25, deadline=None)
@given(x_wall=st.floats(0.02, 0.98))
def test_thin_wall_anywhere_across_the_path_is_never_certified(fast_dmp, x_wall):
    cert = certify(fast_dmp, SafeSet(avoid=[Box([x_wall, 0.0], [1e-5, 0.5])]))
    assert not cert.certified


def test_fast_thin_obstacle_passing_between_samples_is_not_certified():
    """A 10 um wall sweeping at 100 m/s across a motion on the x axis crosses it midway between two
    certificate samples, 5 cm from the wall's position at either: only the obstacle-speed term
    of the between-samples bound can refuse the stretch, and the finer grid over it finds the
    crossing."""
    dmp = DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=1.0, n=201))
    dt = dmp.tau / 2000
    t_cross = 1000.5 * dt
    wall = Moving(Box([0.5, -100.0 * t_cross], [2.0, 1e-5]), [0.0, 100.0])
    safe = SafeSet(avoid=[wall])
    t, y, _, _ = dmp.rollout(samples_per_tau=2000)  # the certificate's own grid
    assert safe.h(y, t).min() > 0.02
    cert = certify(dmp, safe)
    assert not cert.certified and "leaves the safe set" in cert.reason
    assert cert.t_min == pytest.approx(t_cross)


def test_fast_thin_obstacle_missed_by_every_grid_is_not_certified():
    """The same wall crossing a quarter of the way between two samples of the finest grid (8 times
    finer): no sample sees it, only the obstacle-speed term of the bound."""
    dmp = DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=1.0, n=201))
    t_cross = 1000.5 * dmp.tau / 2000 + dmp.tau / 16000 / 4
    wall = Moving(Box([0.5, -100.0 * t_cross], [2.0, 1e-5]), [0.0, 100.0])
    cert = certify(dmp, SafeSet(avoid=[wall]))
    assert cert.min_h > 1e-3 and cert.refinements == 3  # 1.5 mm from the nearest sample
    assert not cert.certified and "too thin to prove" in cert.reason


# ------------------------------------------------------------------ after t_end


def test_tail_radius_contains_the_motion_after_t_end():
    slow_phase = DMP(alpha_s=1.0).fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], n=201, lift=0.3))
    # so far away that the tail ball at t_end = 3 tau is proved safe (no later t_end is tried)
    cert = certify(slow_phase, SafeSet(avoid=[Sphere([50.0, 50.0], 0.1)]), goal_tolerance=1.0)
    assert cert.t_end == pytest.approx(3 * slow_phase.tau)
    t, y, _, _ = slow_phase.rollout(t_end=30 * slow_phase.tau, samples_per_tau=500)
    after = np.linalg.norm(y[t >= cert.t_end] - slow_phase.goal, axis=1)
    assert after.max() <= cert.tail_radius
    assert after.max() > 1e-4  # s(3 tau) = exp(-3): the forcing still moves the motion after t_end


def test_a_tail_ball_not_proved_safe_at_t_end_is_tried_again_from_a_later_time():
    """With a slow phase the ball at 3 tau (radius about 8) reaches a sphere 6.3 from the goal;
    the one at 4 tau (about 3) does not. The motion judged still ends at t_end = 3 tau."""
    slow_phase = DMP(alpha_s=1.0).fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], n=201, lift=0.3))
    clearance = float(FAR_AWAY.h(slow_phase.goal[None])[0])
    cert = certify(slow_phase, FAR_AWAY, goal_tolerance=1.0)
    assert cert.certified, cert.reason
    assert cert.t_end == pytest.approx(4 * slow_phase.tau) and cert.tail_radius < clearance
    assert cert.motion.t[-1] == pytest.approx(3 * slow_phase.tau)
    assert cert.goal_error == pytest.approx(np.linalg.norm(cert.motion.y[-1] - slow_phase.goal))
    t, y, _, _ = slow_phase.rollout(t_end=30 * slow_phase.tau, samples_per_tau=500)
    after = np.linalg.norm(y[t >= cert.t_end] - slow_phase.goal, axis=1)
    assert after.max() <= cert.tail_radius


@pytest.mark.parametrize(
    "alpha_z, beta_z, tau",
    [
        (25.0, 6.25, 1.0),
        (25.0, 6.25, 0.3),
        (10.0, 1.0, 2.0),
        (50.0, 30.0, 1.5),
        (1e-3, 0.1, 1.0),
        (0.5, 1e-3, 3.0),
    ],
)
def test_lyapunov_matrix_solves_its_equation_and_is_positive_definite(alpha_z, beta_z, tau):
    P, lam_min, lam_max, norm_A = _lyapunov(alpha_z, beta_z, tau)
    A = _system_matrix(alpha_z, beta_z, tau)
    assert np.allclose(A.T @ P + P @ A, -np.eye(2), atol=1e-12 * np.abs(P).max())
    assert np.array_equal(P, P.T) and 0 < lam_min <= lam_max
    np.testing.assert_allclose(np.linalg.eigvalsh(P)[-1], lam_max, rtol=1e-14)
    # the smaller one from the determinant: LAPACK's is only accurate to eps * lam_max
    assert abs(np.linalg.eigvalsh(P)[0] - lam_min) <= 1e-14 * lam_max
    np.testing.assert_allclose(lam_min * lam_max, np.linalg.det(P), rtol=1e-10)
    np.testing.assert_allclose(norm_A, np.linalg.svd(A, compute_uv=False)[0], rtol=1e-14)


def _sphere_beyond_goal(dmp, clearance, radius=0.05):
    """A sphere down-right of the goal (away from the lifted approach) at ``clearance`` from it."""
    direction = np.array([1.0, -1.0]) / np.sqrt(2)
    return Sphere(dmp.goal + (clearance + radius) * direction, radius)


def test_goal_whose_tail_ball_touches_an_obstacle_is_not_certified():
    """A slow phase keeps the tail ball large (1.09 at 5 tau, the latest the certificate tries):
    an obstacle inside it, clear of the motion, cannot be proved safe after the sampled interval."""
    slow_phase = DMP(alpha_s=1.0).fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], n=201, lift=0.3))
    R = certify(slow_phase, FAR_AWAY, t_end=5 * slow_phase.tau).tail_radius
    cert = certify(slow_phase, SafeSet(avoid=[_sphere_beyond_goal(slow_phase, R / 2)]))
    assert cert.lower_bound > 0 and cert.goal_error < cert.goal_tolerance  # the sampled motion is fine
    assert cert.tail_lower_bound < 0 and cert.t_end == pytest.approx(5 * slow_phase.tau)
    assert not cert.certified and "not proved safe" in cert.reason


def test_goal_clear_of_its_tail_ball_is_certified(lifted_dmp):
    R = certify(lifted_dmp, FAR_AWAY).tail_radius
    cert = certify(lifted_dmp, SafeSet(avoid=[_sphere_beyond_goal(lifted_dmp, 2 * R)]))
    assert cert.certified, cert.reason


def test_obstacle_reaching_the_goal_after_t_end_is_not_certified(lifted_dmp):
    # crosses the goal at t = 6 s, long after t_end = 3 s; at most 0.9 m/s
    passer = Moving(Sphere([1.0, -5.4], 0.1), [0.0, 0.9])
    safe = SafeSet(avoid=[passer])
    cert = certify(lifted_dmp, safe)
    t, y, _, _ = cert.motion
    assert safe.h(y, t).min() > 1.5  # far from the whole sampled motion
    assert not cert.certified and "after t = " in cert.reason


# ------------------------------------------------------------------ the bound is a bound

CROSSING = SafeSet(
    avoid=[Sphere([0.45, 0.42], 0.1), Moving(Sphere([0.8, -0.4], 0.1), [0.0, 0.8])], blend=0.05
)
"""A sphere on the lifted path and one sweeping across it at 0.8 m/s."""


@settings(max_examples=6, deadline=None)
@given(zeta=arrays(np.float64, (20, 2), elements=st.floats(-200.0, 200.0)))
def test_lower_bound_is_below_the_true_minimum_of_h_on_a_20x_finer_independent_integration(lifted_dmp, zeta):
    dmp = lifted_dmp.with_task(weights=lifted_dmp.weights - zeta)
    cert = certify(dmp, CROSSING)
    t = np.linspace(0, cert.t_end, int(round(cert.t_end / dmp.tau * 40_000)) + 1)
    y, _ = reference_motion(dmp, t, rtol=1e-10)
    true_min = CROSSING.h(y, t).min()
    assert cert.lower_bound <= true_min
    assert true_min - cert.lower_bound < 5e-3  # and not vacuous: measured 6e-4 .. 8e-4
    assert cert.min_h >= true_min - 1e-9  # the samples are points of the motion


def test_certificate_to_dict_is_plain_data(lifted_dmp):
    data = certify(lifted_dmp, FAR_AWAY).to_dict()
    assert data["certified"] is True and isinstance(data["y_min"], list)
    assert {"reason", "min_h", "t_min", "lower_bound", "tail_radius", "tail_lower_bound"} <= set(data)


# ------------------------------------------------------------------ h evaluated where it must be

SCREENED = 16
"""The first stride of a screened certificate (a Cartesian set is screened only when asked)."""


def test_thin_wall_between_coarse_samples_of_a_screened_certificate_is_not_certified(fast_dmp):
    t, y, _, _ = fast_dmp.rollout(samples_per_tau=2000)
    coarse = y[::SCREENED]
    k = int(np.argmax(np.diff(coarse[:, 0])))
    wall = SafeSet(avoid=[Box([0.5 * (coarse[k, 0] + coarse[k + 1, 0]), 0.0], [1e-5, 0.5])])
    assert wall.h(coarse).min() > 1e-3  # the first evaluations do not see it
    cert = certify(fast_dmp, wall, stride=SCREENED)
    assert not cert.certified and cert.lower_bound < 0 and cert.n_evaluated < cert.n_samples


def test_a_dip_below_zero_inside_a_coarse_window_is_refined_and_reported_at_its_sample(lifted_dmp):
    t, y, _, _ = lifted_dmp.rollout(samples_per_tau=2000)
    j = 1000 + SCREENED // 2 + 3  # no first evaluation there
    normal = np.array([0.0, 1.0])
    ball = Sphere(y[j] + normal * (0.01 - 1e-4), 0.01)  # 0.1 mm into the ball at sample j only
    safe = SafeSet(avoid=[ball])
    assert safe.h(y[::SCREENED]).min() > 0
    cert = certify(lifted_dmp, safe, stride=SCREENED)
    assert not cert.certified and "leaves the safe set" in cert.reason
    assert cert.min_h < 0 and ball(np.array([cert.y_min]))[0] == pytest.approx(cert.min_h)
    assert cert.min_h == pytest.approx(safe.h(y).min())
    assert cert.n_evaluated < cert.n_samples


@pytest.mark.parametrize("seed", range(8))
def test_screened_lower_bound_is_below_the_minimum_of_h_on_a_20x_finer_independent_grid(lifted_dmp, seed):
    """Random perturbations of the lifted motion among a fixed and a moving sphere."""
    rng = np.random.default_rng(seed)
    dmp = lifted_dmp.with_task(weights=lifted_dmp.weights - rng.normal(0.0, 30.0, (20, 2)))
    cert = certify(dmp, CROSSING, stride=SCREENED)
    t = np.linspace(0, cert.t_end, int(round(cert.t_end / dmp.tau * 40_000)) + 1)
    y, _ = reference_motion(dmp, t, rtol=1e-10)
    true_min = CROSSING.h(y, t).min()
    assert cert.lower_bound <= true_min
    assert cert.min_h >= true_min - 1e-9
    if true_min > 0:
        assert true_min - cert.lower_bound < 5e-3
    uniform = certify(dmp, CROSSING, stride=1)
    assert uniform.n_evaluated == uniform.n_samples
    assert cert.certified >= uniform.certified  # what the uniform certificate certifies, this one does


@pytest.mark.parametrize("name", ["wall.yaml", "fidelity.yaml", "cone.yaml"])
def test_what_the_uniform_certificate_certifies_on_the_experiments_the_screened_one_does(name):
    problem = load_scenario(EXPERIMENTS / name).problem
    result = solve(problem, method="exact")
    args = (result.dmp, problem.safe_set, problem.t_end)
    uniform, screened = certify(*args, stride=1), certify(*args, stride=SCREENED)
    assert uniform.certified and screened.certified
    assert 0 <= screened.lower_bound <= uniform.lower_bound
    assert screened.n_evaluated < uniform.n_evaluated == uniform.n_samples


def test_a_joint_space_motion_is_screened_and_judged_as_with_h_everywhere():
    arm = toy_arm()
    safe = JointSafeSet(arm, world=SafeSet(avoid=[Sphere([0.6, 0.0, 0.3], 0.05)]), blend=0.01)
    lift = DMP(n_basis=20).fit(*min_jerk_demo([-1.0, -0.6, 0.8], [1.0, -0.6, 0.8], duration=1.0))
    through = DMP(n_basis=20).fit(*min_jerk_demo([-1.0, -0.3, 0.8], [1.0, -0.3, 0.8], duration=1.0))
    for dmp in (lift, through):
        screened, uniform = certify(dmp, safe), certify(dmp, safe, stride=1)
        assert screened.n_evaluated < uniform.n_evaluated
        assert screened.certified == uniform.certified
        assert screened.lower_bound <= uniform.lower_bound
        t = np.linspace(0, screened.t_end, 60_001)
        y, _ = reference_motion(dmp, t, rtol=1e-10)
        assert screened.lower_bound <= safe.h(y, t).min()
    assert certify(lift, safe).certified and not certify(through, safe).certified


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 50), st.integers(1, 9)), elements=st.floats(-1e150, 1e150))
)
def test_the_largest_distance_between_runs_is_numpys_largest_row_norm_to_the_bit(D):
    assert _largest_norm(D) == np.linalg.norm(D, axis=1).max()
