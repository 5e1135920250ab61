"""Specification of cdmp.dmp: the RK4 roll-out, the fit, time scaling, sensitivities, JSON form."""

import json

import numpy as np
import pytest
from conftest import min_jerk_demo, reference_motion

from cdmp import DMP
from cdmp.dmp import _system_matrix, forcing_features, integrate, phase


def python_rk4(alpha_z, beta_z, tau, dt, x0, F):
    """Textbook RK4 for ``d/dt [e, z] = A [e, z] + [0, f(t) / tau]``, one step at a time.

    ``F`` holds ``f`` at ``t = 0, dt/2, ..., n_steps dt``, shape (2 n_steps + 1, m); ``x0`` has
    shape (2, m). Returns (n_steps + 1, 2, m).
    """
    A = _system_matrix(alpha_z, beta_z, tau)

    def rhs(half_step, x):
        return A @ x + np.vstack([np.zeros_like(x[1]), F[half_step] / tau])

    xs = [np.asarray(x0, dtype=float)]
    for k in range((len(F) - 1) // 2):
        x = xs[-1]
        k1 = rhs(2 * k, x)
        k2 = rhs(2 * k + 1, x + dt / 2 * k1)
        k3 = rhs(2 * k + 1, x + dt / 2 * k2)
        k4 = rhs(2 * k + 2, x + dt * k3)
        xs.append(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return np.array(xs)


def motion_size(Y):
    """Diagonal of the bounding box of a motion Y (n, d)."""
    return float(np.linalg.norm(np.ptp(Y, axis=0)))


# ---------------------------------------------------------------------------------------------- fixtures


def test_min_jerk_demo_goes_from_start_to_goal_from_rest_to_rest_with_its_lift_at_mid_motion():
    T, Y = min_jerk_demo([0.0, 0.0, 0.0], [0.6, 0.4, 0.0], duration=2.0, n=401, lift=0.2)
    np.testing.assert_allclose(Y[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(Y[-1], [0.6, 0.4, 0.0], atol=1e-15)
    V = np.gradient(Y, T, axis=0)
    assert np.abs(V[[0, -1]]).max() < 1e-3 * np.abs(V).max()
    np.testing.assert_allclose(Y[200], [0.3, 0.2, 0.2], atol=1e-12)  # lifted along z at t = 1 s


# ---------------------------------------------------------------------------------------------- RK4


def test_integrate_equals_a_plain_python_rk4_loop():
    rng = np.random.default_rng(1)
    alpha_z, beta_z, tau, dt, n_steps = 25.0, 6.25, 0.8, 0.8 / 300, 900
    F = 50 * np.sin(np.linspace(0, 7, 2 * n_steps + 1))[:, None] * rng.normal(size=3)
    x0 = rng.normal(size=(2, 3))
    fast = integrate(alpha_z, beta_z, tau, dt, x0, F)
    slow = python_rk4(alpha_z, beta_z, tau, dt, x0, F)
    assert fast.shape == (n_steps + 1, 2, 3)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-11 * np.abs(slow).max())


@pytest.mark.parametrize("n_steps", [0, 1, 2, 3])
def test_integrate_handles_the_shortest_grids_like_python_rk4(n_steps):
    rng = np.random.default_rng(n_steps)
    F = rng.normal(size=(2 * n_steps + 1, 2))
    x0 = rng.normal(size=(2, 2))
    fast = integrate(10.0, 2.5, 1.0, 0.01, x0, F)
    slow = python_rk4(10.0, 2.5, 1.0, 0.01, x0, F)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-13)


def test_rollout_is_the_solution_of_the_dmp_ode(dmp_2d):
    rng = np.random.default_rng(2)
    dmp = dmp_2d.with_task(weights=dmp_2d.weights + 100 * rng.normal(size=dmp_2d.weights.shape))
    t, y, yd, ydd = dmp.rollout(samples_per_tau=1000, yd0=[0.5, -1.0])
    y_ref, yd_ref = reference_motion(dmp, t, yd0=[0.5, -1.0])
    assert np.abs(y - y_ref).max() < 1e-8
    assert np.abs(yd - yd_ref).max() < 1e-7


def test_rollout_starts_at_y0_from_rest_and_ends_at_3_tau(dmp_3d):
    t, y, yd, ydd = dmp_3d.rollout(samples_per_tau=100)
    assert t[0] == 0 and t[-1] == pytest.approx(3 * dmp_3d.tau)
    assert len(t) == 301 and y.shape == yd.shape == ydd.shape == (301, 3)
    np.testing.assert_allclose(y[0], dmp_3d.y0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(yd[0], 0.0)


@pytest.mark.parametrize("tau", [0.1, 0.3, 0.7, 1.0, 1.9, 2.8])
def test_rollout_over_3_tau_takes_3_samples_per_tau_steps_for_any_tau(dmp_2d, tau):
    t, _, _, _ = dmp_2d.with_task(tau=tau).rollout(samples_per_tau=2000)
    assert len(t) == 6001


@pytest.mark.parametrize("tau", [0.7, 1.3, 2.9])
def test_a_rollout_after_one_on_a_grid_twice_as_fine_reuses_its_basis_and_equals_one_alone(
    dmp_3d, tau, monkeypatch
):
    from cdmp import dmp as dmp_module

    dmp = dmp_3d.with_task(tau=tau)
    monkeypatch.setattr(dmp_module, "_FEATURES", dmp_module.RecentCache(8))
    alone = dmp.rollout(3 * tau, 1000)
    monkeypatch.setattr(dmp_module, "_FEATURES", dmp_module.RecentCache(8))
    dmp.rollout(3 * tau, 2000)
    computed = []
    monkeypatch.setattr(dmp_module, "forcing_features", lambda *a: computed.append(1) or forcing_features(*a))
    after = dmp.rollout(3 * tau, 1000)
    assert computed == []
    for a, b in zip(alone, after):
        assert np.array_equal(a, b)


def test_rollout_acceleration_is_the_derivative_of_its_velocity(dmp_3d):
    t, y, yd, ydd = dmp_3d.rollout(samples_per_tau=4000)
    central = (yd[2:] - yd[:-2]) / (t[2:] - t[:-2])[:, None]
    assert np.abs(central - ydd[1:-1]).max() < 1e-4 * np.abs(ydd).max()


def test_basis_centres_are_the_phase_at_evenly_spaced_times_and_neighbours_overlap_at_exp_minus_1():
    dmp = DMP(n_basis=10, alpha_s=3.0)
    np.testing.assert_allclose(dmp.centers, phase(np.linspace(0, 1, 10), 3.0, 1.0), rtol=1e-15)
    c, h = dmp.centers, dmp.widths
    np.testing.assert_allclose(np.exp(-h[:-1] * (c[1:] - c[:-1]) ** 2), np.exp(-1), rtol=1e-12)


def test_forcing_features_are_s_times_normalised_gaussians():
    dmp = DMP(n_basis=6)
    s = np.linspace(0.01, 1, 7)
    psi = np.exp(-dmp.widths * (s[:, None] - dmp.centers) ** 2)
    np.testing.assert_allclose(
        forcing_features(s, dmp.centers, dmp.widths),
        s[:, None] * psi / psi.sum(axis=1, keepdims=True),
        rtol=1e-12,
    )


def test_forcing_features_stay_finite_far_from_every_centre():
    dmp = DMP()
    features = forcing_features(np.array([1e-12, 50.0]), dmp.centers, dmp.widths)
    assert np.all(np.isfinite(features))
    np.testing.assert_allclose(features.sum(axis=1), [1e-12, 50.0])  # s times a convex combination


# ---------------------------------------------------------------------------------------------- fit


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_fit_reproduces_a_min_jerk_demonstration_within_1e_3_of_its_size(d):
    rng = np.random.default_rng(10 + d)
    start, goal = rng.normal(size=d), rng.normal(size=d)
    T, Y = min_jerk_demo(start, goal, duration=1.5, n=201, lift=0.3 if d > 1 else 0.0)
    dmp = DMP().fit(T, Y)
    # 1000 steps per tau put every 5th grid point on a demonstration sample (200 intervals per tau)
    t, y, _, _ = dmp.rollout(samples_per_tau=1000)
    np.testing.assert_allclose(t[:1001:5], T, atol=1e-12)
    error = np.abs(y[:1001:5] - Y).max() / motion_size(Y)
    assert error < 1e-3  # measured 1.0e-4 .. 1.6e-4


def test_fit_sets_start_goal_tau_and_weight_shapes(demo_3d):
    T, Y = demo_3d
    dmp = DMP(n_basis=15).fit(T + 7.0, Y)  # the clock may start anywhere
    np.testing.assert_array_equal(dmp.y0, Y[0])
    np.testing.assert_array_equal(dmp.goal, Y[-1])
    assert dmp.tau == pytest.approx(T[-1] - T[0])
    assert dmp.weights.shape == (15, 3) and dmp.n_dims == 3
    assert dmp.centers.shape == dmp.widths.shape == (15,)


def test_fit_returns_a_copy_and_leaves_the_template_unfitted(demo_2d):
    template = DMP()
    template.fit(*demo_2d)
    assert template.weights is None and template.tau is None


def test_fit_of_a_dmp_rollout_recovers_that_rollout(dmp_2d):
    rng = np.random.default_rng(3)
    source = dmp_2d.with_task(weights=dmp_2d.weights + 50 * rng.normal(size=dmp_2d.weights.shape))
    t, y, _, _ = source.rollout(t_end=source.tau, samples_per_tau=2000)
    refit = DMP().fit(t, y)
    _, y_refit, _, _ = refit.rollout(t_end=source.tau, samples_per_tau=2000)
    assert np.abs(y_refit - y).max() < 1e-3 * motion_size(y)


def test_fit_accepts_a_1d_demonstration_as_a_vector():
    T, Y = min_jerk_demo([0.0], [2.0], n=101)
    dmp = DMP().fit(T, Y[:, 0])
    assert dmp.n_dims == 1 and dmp.goal.tolist() == [2.0]


# ------------------------------------------------------------------ generalisation: goal and time


def test_dmp_converges_to_a_new_goal_and_start(dmp_2d):
    new = dmp_2d.with_task(y0=[0.2, -0.5], goal=[-1.0, 2.0])
    np.testing.assert_array_equal(new.weights, dmp_2d.weights)  # weights are effective: unchanged
    t, y, yd, _ = new.rollout(samples_per_tau=1000)
    np.testing.assert_allclose(y[0], [0.2, -0.5], rtol=0, atol=1e-15)
    assert np.linalg.norm(y[-1] - new.goal) < 1e-4  # measured 2e-6
    assert np.linalg.norm(yd[-1]) < 1e-3


def test_doubling_tau_doubles_the_time_of_the_same_path(dmp_3d):
    slow = dmp_3d.with_task(tau=2 * dmp_3d.tau)
    t1, y1, yd1, ydd1 = dmp_3d.rollout(samples_per_tau=500)
    t2, y2, yd2, ydd2 = slow.rollout(samples_per_tau=500)
    np.testing.assert_allclose(t2, 2 * t1, rtol=1e-14)
    np.testing.assert_allclose(y2, y1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(yd2, yd1 / 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ydd2, ydd1 / 4, rtol=0, atol=1e-10)


def test_doubling_tau_matches_the_ode_at_doubled_times(dmp_2d):
    slow = dmp_2d.with_task(tau=2 * dmp_2d.tau)
    t1, y1, yd1, _ = dmp_2d.rollout(samples_per_tau=1000)
    y2, yd2 = reference_motion(slow, 2 * t1)
    assert np.abs(y2 - y1).max() < 1e-8
    assert np.abs(2 * yd2 - yd1).max() < 1e-7


# ---------------------------------------------------------------------------------------------- responses


def test_responses_reproduce_rollout_position_velocity_and_acceleration(dmp_3d):
    yd0 = np.array([0.3, -0.2, 0.1])
    dmp = dmp_3d.with_task(y0=[1.0, -1.0, 0.5])
    t, y, yd, ydd = dmp.rollout(samples_per_tau=500, yd0=yd0)
    r = dmp.responses(samples_per_tau=500)
    np.testing.assert_array_equal(r.t, t)
    g, offset, z0, W = dmp.goal, dmp.y0 - dmp.goal, dmp.tau * yd0, dmp.weights
    scale = np.abs(y).max()
    np.testing.assert_allclose(
        g + np.outer(r.P[:, 0], offset) + np.outer(r.P[:, 1], z0) + r.Phi @ W, y, rtol=0, atol=1e-12 * scale
    )
    np.testing.assert_allclose(
        np.outer(r.dP[:, 0], offset) + np.outer(r.dP[:, 1], z0) + r.dPhi @ W,
        yd,
        rtol=0,
        atol=1e-12 * np.abs(yd).max(),
    )
    np.testing.assert_allclose(
        np.outer(r.ddP[:, 0], offset) + np.outer(r.ddP[:, 1], z0) + r.ddPhi @ W,
        ydd,
        rtol=0,
        atol=1e-11 * np.abs(ydd).max(),
    )


def test_perturbing_weights_by_zeta_moves_the_motion_by_minus_phi_zeta(dmp_2d):
    rng = np.random.default_rng(4)
    zeta = 30 * rng.normal(size=dmp_2d.weights.shape)
    _, y_nominal, _, _ = dmp_2d.rollout(samples_per_tau=300)
    _, y_perturbed, _, _ = dmp_2d.with_task(weights=dmp_2d.weights - zeta).rollout(samples_per_tau=300)
    Phi = dmp_2d.responses(samples_per_tau=300).Phi
    np.testing.assert_allclose(y_perturbed, y_nominal - Phi @ zeta, rtol=0, atol=1e-12)


def test_responses_have_the_documented_shapes(dmp_2d):
    r = dmp_2d.responses(t_end=2 * dmp_2d.tau, samples_per_tau=100)
    assert r.t.shape == (201,)
    assert r.P.shape == r.dP.shape == r.ddP.shape == (201, 2)
    assert r.Phi.shape == r.dPhi.shape == r.ddPhi.shape == (201, dmp_2d.n_basis)


# ---------------------------------------------------------------------------------------------- JSON


def test_to_dict_from_dict_round_trip_through_json_reproduces_the_motion(dmp_3d):
    data = json.loads(json.dumps(dmp_3d.to_dict()))
    back = DMP.from_dict(data)
    for name in ("y0", "goal", "weights", "centers", "widths"):
        np.testing.assert_array_equal(getattr(back, name), getattr(dmp_3d, name))
    for name in ("tau", "alpha_z", "beta_z", "alpha_s", "n_basis"):
        assert getattr(back, name) == getattr(dmp_3d, name)
    for a, b in zip(back.rollout(samples_per_tau=200), dmp_3d.rollout(samples_per_tau=200)):
        np.testing.assert_array_equal(a, b)


def test_from_dict_ignores_extra_keys(dmp_2d):
    data = dmp_2d.to_dict() | {"weights_nominal": dmp_2d.weights.tolist()}
    np.testing.assert_array_equal(DMP.from_dict(data).weights, dmp_2d.weights)


# ---------------------------------------------------------------------------------------------- validation


def _demo():
    return min_jerk_demo([0.0, 0.0], [1.0, 1.0], n=20)


def test_fit_rejects_nan_naming_it():
    T, Y = _demo()
    Y[5, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        DMP().fit(T, Y)


def test_fit_rejects_infinite_time_naming_it():
    T, Y = _demo()
    T[-1] = np.inf
    with pytest.raises(ValueError, match="infinite"):
        DMP().fit(T, Y)


@pytest.mark.parametrize("bad", ["repeated", "decreasing"])
def test_fit_rejects_non_increasing_times(bad):
    T, Y = _demo()
    T[7] = T[6] if bad == "repeated" else T[5]
    with pytest.raises(ValueError, match="strictly increasing"):
        DMP().fit(T, Y)


def test_fit_rejects_fewer_than_4_samples():
    T, Y = _demo()
    with pytest.raises(ValueError, match="at least 4 samples, got 3"):
        DMP().fit(T[:3], Y[:3])


@pytest.mark.parametrize("T_shape, Y_shape", [((20,), (19, 2)), ((20, 1), (20, 2)), ((20,), (20, 2, 1))])
def test_fit_rejects_shape_mismatch_naming_both_shapes(T_shape, Y_shape):
    T, Y = np.zeros(T_shape), np.zeros(Y_shape)
    with pytest.raises(ValueError, match=r"T must have shape \(n,\) and Y shape \(n, d\)") as info:
        DMP().fit(T, Y)
    assert str(T_shape) in str(info.value) and str(Y_shape) in str(info.value)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"n_basis": 0}, "n_basis"),
        ({"n_basis": 2.5}, "n_basis"),
        ({"alpha_z": -1.0}, "alpha_z"),
        ({"alpha_s": np.nan}, "alpha_s"),
        ({"beta_z": 0.0}, "beta_z"),
    ],
)
def test_constructor_rejects_bad_meta_parameters_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        DMP(**kwargs)


def test_beta_z_defaults_to_critical_damping():
    assert DMP(alpha_z=40.0).beta_z == 10.0
