"""The exact (condensed) solver: end-to-end scenes, limits, re-planning, and no false certificate."""

import itertools
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import min_jerk_arc, min_jerk_demo, reference_motion
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from toy_robot import toy_arm

import cdmp
from cdmp import DMP, Box, Limits, Moving, Problem, SafeSet, Sphere, ViaPoint, solve
from cdmp._interp import interpolate
from cdmp.joint_safe_set import JointSafeSet
from cdmp.scenario import load_scenario
from cdmp.solvers import Outcome
from cdmp.solvers.exact import Planner, _exchange
from cdmp.solvers.exact._exchange import Task, violated_points
from cdmp.solvers.exact._nlp import capacity
from cdmp.solvers.exact._planner import FALLBACK_STARTS
from cdmp.solvers.shared import path_is_blocked

EXPERIMENTS = Path(cdmp.__file__).resolve().parent / "experiments"


@pytest.fixture(scope="module")
def line3d():
    return DMP().fit(*min_jerk_arc([0, 0, 0], [1, 0, 0], lift=0.05))


def independent_min_h(result, safe_set, factor=10):
    """Re-simulate the result's JSON ``dmp`` block with scipy's DOP853 at ``factor`` x the result's
    sample density and return the smallest exact ``h``."""
    dmp = DMP.from_dict(result.to_dict()["dmp"])
    t = np.linspace(0, 3 * dmp.tau, int(factor * 1000 * 3))
    return safe_set.h(reference_motion(dmp, t, rtol=1e-10)[0], t).min()


def test_sphere_on_the_path_is_avoided_and_certified(line3d):
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])
    r = solve(Problem(line3d, safe), method="exact")
    assert r.certified and r.status == "certified"
    assert r.certificate.lower_bound >= 0
    assert independent_min_h(r, safe) >= 0
    assert np.linalg.norm(r.trajectory["y"][-1] - line3d.goal) < 1e-3


def test_thin_wall_is_crossed_over_the_top(line3d):
    wall = Box([0.5, 0, 0.0], [0.01, 0.3, 0.15])
    safe = SafeSet(avoid=[wall])
    r = solve(Problem(line3d, safe), method="exact")
    assert r.certified
    y = r.trajectory["y"]
    at_wall = np.abs(y[:, 0] - 0.5) < 0.01
    assert at_wall.any() and y[at_wall, 2].min() > 0.15
    assert independent_min_h(r, safe) >= 0


def test_a_wall_across_the_path_is_solved_from_a_detour_first(line3d):
    wall = Box([0.5, 0, 0.0], [0.01, 0.3, 0.15])
    problem = Problem(line3d, SafeSet(avoid=[wall]))
    planner = Planner(problem)
    assert path_is_blocked(problem, planner.R)
    r = planner.solve()
    assert r.certified and r.solver["start_used"].startswith("detour 1") and r.solver["starts"] == 1


def test_a_ball_beside_the_path_keeps_the_nominal_start_first(line3d):
    # the path passes 6 cm from the centre of a 10 cm ball: h grows sideways, not along it
    problem = Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0.06, 0.04], 0.1)]))
    assert not path_is_blocked(problem, Planner(problem).R)
    assert solve(problem, method="exact").solver["start_used"].startswith("nominal")


@pytest.mark.parametrize("limits", [Limits(), Limits(max_speed=2.0, max_acceleration=[30, 30, 40])])
def test_nlp_jacobian_and_hessian_match_central_differences(line3d, limits):
    safe = SafeSet(
        avoid=[Sphere([0.5, 0, 0.04], 0.1), Box([0.3, 0.2, 0], [0.05, 0.05, 0.3], 0.01)], blend=0.02
    )
    vias = [ViaPoint(t=0.4, point=[0.4, 0.0, 0.1], tolerance=0.01)]
    planner = Planner(Problem(line3d, safe, epsilon=0.1, limits=limits, via_points=vias))
    nlps = planner._nlps
    idx = planner.coarse
    task = Task(planner.problem, planner.R, idx)
    # every per-axis bound at every point, as the linear rows after the points' constraints
    assert nlps.impose_limits(task, idx, np.zeros_like(line3d.weights), reach=np.inf) == (limits != Limits())
    nlps.use(64)
    nlps.set_points(task, idx, planner.problem.gamma)
    oracle = nlps.oracle
    rng = np.random.default_rng(0)
    n = line3d.weights.size
    z = 5 * rng.normal(size=n)
    lam = -rng.uniform(size=oracle.n_g)
    lam[len(idx) * oracle.n_c : 64 * oracle.n_c] = 0  # padding slots carry no multipliers
    g, J = oracle.jacobian(z)
    J = J.reshape(oracle.n_g, n, order="F")
    assert np.array_equal(g, oracle.values(z))
    # the padding slots hold the first point's data, so their constraints and rows are its own
    slots = 64 * oracle.n_c
    for rows in (g[:slots].reshape(64, oracle.n_c, 1), J[:slots].reshape(64, oracle.n_c, n)):
        assert np.array_equal(rows[len(idx) :], np.broadcast_to(rows[0], rows[len(idx) :].shape))
    e = 1e-6
    J_fd = np.array([(oracle.values(z + e * u) - oracle.values(z - e * u)) / (2 * e) for u in np.eye(n)]).T
    assert np.abs(J - J_fd).max() <= 1e-6 * max(1.0, np.abs(J).max())

    def lagrangian_gradient(z):
        return 2 * z + oracle.jacobian(z)[1].reshape(oracle.n_g, n, order="F").T @ lam

    H_fd = np.array(
        [(lagrangian_gradient(z + e * u) - lagrangian_gradient(z - e * u)) / (2 * e) for u in np.eye(n)]
    ).T
    H = oracle.hessian(z, np.array([1.0]), lam, floor=0.0)
    assert np.abs(H - H_fd).max() <= 1e-5 * max(1.0, np.abs(H).max())
    # what the solvers receive: IPOPT the upper triangle, unmodified; the SQP the full matrix
    ipopt = oracle.functions("ipopt")["hess_lag"](z, [], 1.0, lam)
    assert np.allclose(np.asarray(ipopt), np.triu(H), rtol=1e-12, atol=1e-12)
    sqp_jac = oracle.functions("sqpmethod")["jac_fg"](z, [])
    assert np.allclose(np.asarray(sqp_jac[3]), J) and np.allclose(np.asarray(sqp_jac[1]).ravel(), 2 * z)
    assert np.linalg.eigvalsh(oracle.hessian(z, np.array([1.0]), 50 * lam)).min() >= 0.1 - 1e-9

    # the floor raises the eigenvalues below it to it and keeps the others and the eigenvectors,
    # with multipliers at every point and at one point only (its curvature in a smaller span)
    def alone(k):  # the multipliers of point k only
        m = np.zeros_like(lam)
        m[k * oracle.n_c : (k + 1) * oracle.n_c] = lam[k * oracle.n_c : (k + 1) * oracle.n_c]
        return m

    lowest = [
        np.linalg.eigvalsh(oracle.hessian(z, np.array([0.0]), alone(k), 0.0)).min() for k in range(len(idx))
    ]
    k = int(np.argmin(lowest))
    assert lowest[k] < 0
    # (and without the objective's curvature, where the floor raises the whole space)
    for lam_f, multipliers in ((1.0, 50 * lam), (1.0, 10 / -lowest[k] * alone(k)), (0.0, alone(k))):
        ev, V = np.linalg.eigh(oracle.hessian(z, np.array([lam_f]), multipliers, floor=0.0))
        assert ev.min() < 0.1
        floored = oracle.hessian(z, np.array([lam_f]), multipliers)
        assert np.abs(floored - (V * np.maximum(ev, 0.1)) @ V.T).max() <= 1e-12 * max(1.0, np.abs(ev).max())


def test_hessian_entries_negligible_against_its_largest_are_set_to_zero_and_no_others():
    from cdmp.solvers.exact._oracle import NEGLIGIBLE, _flushed

    # subnormal and near-subnormal entries (LAPACK runs several times slower on them) go; an entry
    # just above the threshold, however small, stays
    a = np.array([2.0, -1e-300, 5e-324, 1e-20, -3 * NEGLIGIBLE, -0.5 * NEGLIGIBLE, 0.0])
    assert _flushed(a.copy()).tolist() == [2.0, 0.0, 0.0, 1e-20, -3 * NEGLIGIBLE, 0.0, 0.0]
    assert not _flushed(np.zeros((2, 2))).any()


def test_a_noisy_demonstration_beside_a_thin_wall_reaches_its_goal_certified():
    # 2 mm of noise makes weights of ~17000 (100 times alpha_z beta_z times the motion size) and a
    # nominal motion that ends 1.9 mm from its goal at t_end (the tolerance is 1.3 mm): reaching it
    # needs a perturbation as large as the weights, and a goal constraint as precise as its bound
    t = np.linspace(0, 1, 201)
    Y = np.outer(10 * t**3 - 15 * t**4 + 6 * t**5, [0.6, 0, 0]) + np.outer(
        64 * t**3 * (1 - t) ** 3, [0, 0, 0.05]
    )
    dmp = DMP().fit(t, Y + np.random.default_rng(1).normal(0, 0.002, Y.shape))
    safe = SafeSet(avoid=[Box([0.3, 0, -0.1], [0.003, 0.3, 0.16])], margin=0.005)
    problem = Problem(dmp, safe)
    assert np.linalg.norm(dmp.rollout(problem.t_end)[1][-1] - dmp.goal) > problem.goal_tol
    r = solve(problem, method="exact")
    assert r.certified and r.certificate.goal_error <= problem.goal_tol
    assert independent_min_h(r, safe) >= 0


def test_stay_inside_workspace_box_is_certified(line3d):
    safe = SafeSet(stay_inside=[Box([0.5, 0, 0.0], [0.6, 0.2, 0.03])])
    _, y_nom, _, _ = line3d.rollout()
    assert safe.h(y_nom).min() < 0  # the nominal lift leaves the workspace
    r = solve(Problem(line3d, safe), method="exact")
    assert r.certified
    assert r.trajectory["y"][:, 2].max() <= 0.03


def test_smooth_union_of_several_obstacles(line3d):
    safe = SafeSet(
        avoid=[
            Sphere([0.3, 0.0, 0.03], 0.06),
            Sphere([0.38, 0.0, 0.03], 0.06),
            Sphere([0.7, 0.05, 0.0], 0.07),
        ],
        blend=0.03,
    )
    r = solve(Problem(line3d, safe), method="exact")
    assert r.certified
    assert independent_min_h(r, safe) >= 0


def test_moving_obstacle_is_avoided_in_time(line3d):
    # a sphere sliding along -y crosses the path around t = 0.5 s
    safe = SafeSet(avoid=[Moving(Sphere([0.5, 0.3, 0.0], 0.08), [0.0, -0.6, 0.0])])
    r = solve(Problem(line3d, safe), method="exact")
    assert r.certified
    assert safe.speed == pytest.approx(0.6)
    assert independent_min_h(r, safe) >= 0


def test_two_dimensional_stroke_around_a_box():
    dmp = DMP().fit(*min_jerk_arc([0, 0], [0.3, 0.2]))
    safe = SafeSet(avoid=[Box([0.15, 0.1], [0.03, 0.03])])
    r = solve(Problem(dmp, safe), method="exact")
    assert r.certified
    assert independent_min_h(r, safe) >= 0


def test_new_goal_is_reached_safely(line3d):
    task = line3d.with_task(goal=[0.8, 0.3, 0.1])
    safe = SafeSet(avoid=[Sphere([0.4, 0.15, 0.07], 0.08)])
    r = solve(Problem(task, safe), method="exact")
    assert r.certified
    assert np.linalg.norm(r.trajectory["y"][-1] - [0.8, 0.3, 0.1]) < 1e-3


def test_speed_and_acceleration_limits_hold_on_the_dense_grid(line3d):
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])
    free = solve(Problem(line3d, safe), method="exact")
    _, _, yd, ydd = free.dmp.rollout()
    # limits 10 % below what the motion does without them
    max_speed = 0.9 * np.linalg.norm(yd, axis=1).max()
    max_acc = 0.9 * np.abs(ydd).max()
    limits = Limits(max_speed=max_speed, max_acceleration=[max_acc] * 3)
    r = solve(Problem(line3d, safe, limits=limits), method="exact")
    assert r.certified
    _, _, yd, ydd = r.dmp.rollout(samples_per_tau=4000)
    assert np.linalg.norm(yd, axis=1).max() <= max_speed * 1.001
    assert np.abs(ydd).max() <= max_acc * 1.001


def test_deviation_bound_and_via_point_hold(line3d):
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0.0], 0.05)])
    via = ViaPoint(t=0.25, point=np.array([0.2, 0.05, 0.03]), tolerance=0.01)
    r = solve(Problem(line3d, safe, epsilon=0.12, via_points=[via]), method="exact")
    assert r.certified
    t, y, _, _ = r.dmp.rollout()
    _, y_nom, _, _ = line3d.rollout()
    assert np.linalg.norm(y - y_nom, axis=1).max() <= 0.12 * 1.001
    k = int(np.argmin(np.abs(t - 0.25)))
    assert np.linalg.norm(y[k] - via.point) <= 0.01 * 1.01


def test_a_via_point_is_imposed_where_its_requirement_judges_the_motion(line3d):
    # Problem.violations interpolates the certificate's samples linearly at the via point's time,
    # between grid times (0.2537 s is not one): the target row is that interpolation as a
    # function of zeta
    via = ViaPoint(t=0.2537, point=np.array([0.2, 0.05, 0.03]), tolerance=0.01)
    problem = Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.0], 0.05)]), via_points=[via])
    planner = Planner(problem)
    target, goal = Task(problem, planner.R, planner.coarse).targets
    zeta = np.random.default_rng(0).normal(size=line3d.weights.shape)
    t, y, _, _ = line3d.with_task(weights=line3d.weights - zeta).rollout(samples_per_tau=1000)
    at_via = target.y_nominal - target.phi @ zeta
    assert np.abs(at_via - interpolate(via.t, t, y)[0]).max() <= 1e-12
    assert np.abs(goal.y_nominal - goal.phi @ zeta - y[-1]).max() <= 1e-12


def test_replanning_reuses_the_structure_and_warm_starts(line3d):
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])
    planner = Planner(Problem(line3d, safe))
    first = planner.solve()
    assert first.certified
    again = planner.solve(goal=line3d.goal + [0, 0.05, 0])
    assert again.certified and again.timing["build_s"] == 0.0
    assert again.solver["start_used"].startswith("previous")
    moved = SafeSet(avoid=[Sphere([0.45, 0.02, 0.04], 0.1)])
    assert planner.solve(safe_set=moved).certified
    with pytest.raises(ValueError, match="same shapes"):
        planner.solve(safe_set=SafeSet(avoid=[Box([0.5, 0, 0], [0.1, 0.1, 0.1])]))


def test_a_task_solved_again_starts_at_its_solution_with_its_multipliers(line3d):
    # the previous run's per-axis bounds imposed again in their order and its multipliers fitted
    # to the NLP's rows: the solution is then a KKT point at once. Without them SQP took a step
    # from it (here 25 iterations; a Gen3 re-plan stalled there and ended relaxed after 1.0 s)
    limits = Limits(max_speed=[1.6, 0.5, 0.5], max_acceleration=[12.0, 6.0, 6.0])
    planner = Planner(Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)]), limits=limits))
    first = planner.solve()
    rows = list(planner._nlps.rows)
    assert first.certified and first.solver["iterations"] > 0 and rows
    again = planner.solve()
    assert again.solver["start_used"] == "previous / sqpmethod" and again.solver["iterations"] == 0
    assert list(planner._nlps.rows)[: len(rows)] == rows
    np.testing.assert_array_equal(again.zeta, first.zeta)


def test_replanning_starts_from_the_nominal_motion_when_it_is_the_better_start():
    # fidelity.yaml's ball beside the path: 5 cm higher, the goal's nominal motion only grazes it.
    # From the previous solution the SQP found a perturbation 45x larger than from the nominal
    scenario = load_scenario(EXPERIMENTS / "fidelity.yaml")
    problem = scenario.problem
    goal = problem.dmp.goal + [0, 0.05, 0]
    cold = Planner(problem).solve(goal=goal)
    planner = Planner(problem)
    assert planner.solve().certified
    again = planner.solve(goal=goal)
    assert again.certified and again.solver["start_used"].startswith("nominal")
    assert again.solver["cost"] <= 1.01 * cold.solver["cost"]
    # a ball moved off the path leaves the nominal motion safe: zeta = 0, the least perturbation
    far = SafeSet(avoid=[Sphere([0.25, 0.6, 0.03], 0.04)])
    assert planner.solve(safe_set=far).solver["cost"] == 0.0


def test_a_previous_solution_the_fast_solver_cannot_repair_gets_the_robust_one_after_the_next_start(line3d):
    # a Gen3 re-plan after its box moved 5 cm: SQP failed from the previous solution, IPOPT then
    # ran into the 10 s limit from it, and SQP from the nominal motion took 6 iterations
    planner = Planner(Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])))
    assert planner.solve().certified
    task = Task(planner.problem, planner.R, planner.coarse)
    order = [(s.name, s.solver) for s in itertools.islice(planner._starts(task, planner._warm), 4)]
    assert not task.blocked and not planner._nominal_first(task, planner._warm.zeta)
    assert order == [
        ("previous", "sqpmethod"),
        ("nominal", "sqpmethod"),
        ("previous", "ipopt"),
        ("detour 1", "sqpmethod"),
    ]


def test_every_start_gets_the_robust_solver_after_the_next_start_and_only_the_first_three(line3d):
    # a generated wall: IPOPT ran to its 100 iterations twice (1.1 s) from the detour SQP had
    # cycled on, and SQP solved the next detour in 3 iterations
    planner = Planner(Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])))
    task = Task(planner.problem, planner.R, planner.coarse)
    order = [(s.name, s.solver) for s in planner._starts(task, None)]
    fast = [name for name, solver in order if solver == "sqpmethod"]
    robust = [name for name, solver in order if solver == "ipopt"]
    assert fast[:2] == ["nominal", "detour 1"] and robust == fast[:FALLBACK_STARTS]
    for name in robust:
        after = fast[fast.index(name) + 1] if fast.index(name) + 1 < len(fast) else None
        assert after is None or order.index((after, "sqpmethod")) < order.index((name, "ipopt"))


def test_a_replan_derives_the_tightening_for_its_own_task_like_a_fresh_solve(line3d):
    # the new goal is 1 mm from a ball, less than the first task's delta (2.8 mm): a fresh solve
    # caps delta at half the goal's h, and so must the re-plan
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1), Sphere([1.1, 0, 0], 0.05)])
    planner = Planner(Problem(line3d, safe))
    assert planner.solve().certified and planner.problem.delta > 2e-3
    goal = np.array([1.049, 0.0, 0.0])
    fresh_problem = Problem(line3d.with_task(goal=goal), safe)
    fresh = Planner(fresh_problem).solve()
    again = planner.solve(goal=goal)
    assert fresh.status == again.status == "certified"
    assert planner.problem.tighten is None and fresh_problem.delta == pytest.approx(0.5e-3)


def test_the_nlp_imposes_the_per_axis_bounds_of_the_motion_where_they_may_bind(line3d):
    limits = Limits(max_speed=[1.6, 0.5, 0.5], max_acceleration=[12.0, 12.0, 12.0])
    planner = Planner(Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)]), limits=limits))
    nlps, R, idx = planner._nlps, planner.R, planner.coarse
    task = Task(planner.problem, R, idx)
    Z0 = np.zeros_like(line3d.weights)
    assert nlps.impose_limits(task, idx, Z0)
    # the relative margin of every bound at every point along the nominal motion
    speed, acceleration = 0.995 * np.array([1.6, 0.5, 0.5]), np.full(3, 0.995 * 12.0)
    bounds = {0: (task.nominal[1], R.dPhi, speed), 1: (task.nominal[2], R.ddPhi, acceleration)}

    def margin(key, Z):
        i, k, j, sign = key
        vec, S, b = bounds[k]
        return 1 - sign * (vec[i, j] - S[i] @ Z[:, j]) / b[j]

    every = list(itertools.product(idx.tolist(), (0, 1), range(3), (1, -1)))
    near = {key for key in every if margin(key, Z0) < 0.5}
    assert set(nlps.rows) == near and 0 < len(near) < len(every)
    nlps.use(64)
    nlps.set_points(task, idx, planner.problem.gamma)
    Z = np.random.default_rng(2).normal(scale=50.0, size=Z0.shape)
    rows = nlps.oracle.values(Z.ravel(order="F"))[-nlps.row_capacity :][: len(nlps.rows)]
    assert np.allclose(rows, [margin(key, Z) for key in nlps.rows], rtol=0, atol=1e-12)


def test_bounds_that_come_near_ask_for_another_solve_only_if_the_motion_breaks_them(line3d):
    problem = Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)]))
    free = Planner(problem)
    task = Task(problem, free.R, free.coarse)
    # speed bounds 1.25 times the nominal motion's peak speed: near (margins below LIMIT_REACH)
    # at the fastest points, broken nowhere
    peak = np.maximum(1.25 * np.abs(task.nominal[1]).max(axis=0), 0.1)
    problem = Problem(line3d, problem.safe_set, limits=Limits(max_speed=peak))
    planner = Planner(problem)
    task = Task(problem, planner.R, planner.coarse)
    nlps, idx, Z0 = planner._nlps, planner.coarse.tolist(), np.zeros_like(line3d.weights)
    nlps.use(capacity(len(idx)))
    assert not nlps.widen(task, Z0, idx) and nlps.rows  # imposed, but the motion meets them
    # the motion with its forcing doubled (zeta = -w) breaks them
    nlps.reset_limits()
    assert nlps.widen(task, -line3d.weights, idx)


def test_each_solve_uses_the_nlp_sized_for_its_points_and_keeps_the_others(line3d):
    # IPOPT keeps unused slots in its KKT system: a plan on 33 points in 112 slots took 40 ms per
    # iteration, 7 ms in 48, so a planner must not keep solving in the largest NLP it has built
    near = SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])
    far = SafeSet(avoid=[Sphere([0.5, 2.0, 0.04], 0.1)])
    limits = Limits(max_speed=[1.6, 0.5, 0.5], max_acceleration=12.0)
    planner = Planner(Problem(line3d, near, limits=limits))
    first = planner.solve()  # the exchange loop adds points where the limits bind
    assert first.certified and first.solver["n_points"] > 2 * len(planner.coarse)
    large, oracle = planner._nlps.capacity, planner._nlps.oracle
    again = planner.solve(safe_set=far, warm=False)  # the coarse grid is enough
    assert again.certified and planner._nlps.capacity < large
    assert planner._nlps.capacity >= again.solver["n_points"]
    planner.solve(safe_set=near, warm=False)
    assert planner._nlps.capacity == large and planner._nlps.oracle is oracle  # kept, not rebuilt


def test_a_new_planner_of_the_same_structure_shares_the_nlps_and_another_structure_gets_its_own(line3d):
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])
    first = Planner(Problem(line3d, safe))
    alone = first.solve()
    assert alone.certified
    moved = Planner(Problem(line3d, SafeSet(avoid=[Sphere([0.48, 0.01, 0.04], 0.1)])))
    assert moved.solve().certified and moved._nlps._terms is first._nlps._terms
    bounded = Planner(Problem(line3d, safe, epsilon=0.2))
    assert bounded._nlps._terms is not first._nlps._terms
    with ThreadPoolExecutor(1) as pool:  # an NLP holds the data of the solve in progress
        elsewhere = pool.submit(Planner, Problem(line3d, safe)).result()
    assert elsewhere._nlps._terms is not first._nlps._terms
    assert bounded.solve().certified
    # the NLP the others used in between is given the first planner's own points again
    again = first.solve(warm=False)
    assert again.certified and again.solver["cost"] == pytest.approx(alone.solver["cost"])


def test_a_solve_from_the_point_functions_read_back_from_disk_equals_one_that_made_them(line3d, monkeypatch):
    from cdmp.solvers.exact import _nlp, _oracle

    problem = Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1), Box([0.8, 0.2, 0], [0.05] * 3)]))
    made = Planner(problem).solve()
    # a new process: nothing in memory, the functions on disk
    monkeypatch.setattr(_nlp, "_SHARED", _nlp.RecentCache(8))
    monkeypatch.setattr(_oracle, "_DERIVED", _oracle.RecentCache(16))
    monkeypatch.setattr(_nlp, "_KNOWN", _nlp.RecentCache(16))
    monkeypatch.setattr(_nlp, "point_function", None)  # reading back must not build them
    read = Planner(problem).solve()
    assert made.certified and read.certified
    assert np.array_equal(made.zeta, read.zeta)


def test_a_demonstration_that_holds_still_dodges_a_ball_sweeping_through_it():
    # start = goal: the motion's own size is zero, so the ball's radius is the length unit (the
    # goal tolerance, the tightening and the solver's units); with 1e-9 nothing could move
    T = np.linspace(0.0, 1.0, 200)
    hold = DMP().fit(T, np.tile([0.3, 0.0, 0.2], (200, 1)))
    ball = Sphere([0.3, 1.0, 0.2], 0.05)
    safe = SafeSet(avoid=[Moving(ball, [0.0, -1.0, 0.0])])  # through the start at t = 1 s
    problem = Problem(hold, safe)
    assert problem.scale == 0.05 and problem.goal_tol == pytest.approx(5e-5)
    r = solve(problem, method="exact")
    assert r.certified
    assert independent_min_h(r, safe) >= 0
    assert np.linalg.norm(r.trajectory["y"][-1] - hold.goal) <= problem.goal_tol


def test_start_inside_an_obstacle_is_rejected(line3d):
    with pytest.raises(ValueError, match="start"):
        Problem(line3d, SafeSet(avoid=[Sphere([0, 0, 0], 0.05)]))


def test_impossible_scene_is_not_certified(line3d):
    # a closed shell around the goal (goal in the hollow): every motion must cross it
    safe = SafeSet(avoid=[Sphere([1, 0, 0], 0.2)], stay_inside=[Sphere([1, 0, 0], 0.1)])
    with pytest.raises(ValueError):
        Problem(line3d, safe)  # the start is outside the inner sphere: rejected up front
    # a wall that cuts the workspace in two: no motion can reach the goal
    blocked = SafeSet(
        avoid=[Box([0.5, 0, 0], [0.02, 1.0, 1.0])], stay_inside=[Box([0.5, 0, 0], [0.7, 0.3, 0.3])]
    )
    r = solve(Problem(line3d, blocked), method="exact")
    assert not r.certified and r.status != "certified"
    assert r.certificate.min_h < 0 or r.certificate.lower_bound < 0
    # the solver's own account, SciPy's way: a status of the fixed set, a flag, a message
    assert r.solver["status"] in {o.value for o in Outcome} and r.solver["message"]
    assert r.solver["success"] == (r.solver["status"] == "success")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    cx=st.floats(0.25, 0.75),
    cy=st.floats(-0.08, 0.08),
    cz=st.floats(-0.05, 0.1),
    r=st.floats(0.03, 0.12),
    box=st.booleans(),
)
def test_every_certificate_survives_an_independent_finer_resimulation(line3d, cx, cy, cz, r, box):
    shape = Box([cx, cy, cz], [r / 3, r, r]) if box else Sphere([cx, cy, cz], r)
    safe = SafeSet(avoid=[shape])
    try:
        problem = Problem(line3d, safe)
    except ValueError:
        return  # start or goal inside the obstacle: rejected, nothing to certify
    result = solve(problem, method="exact")
    if result.certified:
        assert independent_min_h(result, safe) >= 0


@pytest.mark.parametrize("method", ["exact", "collocation"])
def test_start_and_goal_closer_to_obstacles_than_the_tightening_are_solvable(line3d, method):
    # 1 mm of clearance at the start and the goal, less than the default delta (2 mm)
    safe = SafeSet(
        avoid=[Sphere([-0.051, 0, 0], 0.05), Sphere([1.051, 0, 0], 0.05), Sphere([0.5, 0, 0.04], 0.1)]
    )
    problem = Problem(line3d, safe)
    assert problem.delta < 1e-3
    r = solve(problem, method=method)
    assert r.certified
    assert independent_min_h(r, safe) >= 0


def test_a_safe_motion_that_breaks_a_requested_bound_is_not_certified(line3d):
    # avoiding this sphere needs a detour of about 0.1 m: a 1 cm deviation bound cannot hold
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])
    r = solve(Problem(line3d, safe, epsilon=0.01), method="exact", max_starts=2)
    assert not r.certified and r.status != "certified"
    if r.certificate.certified:
        assert "max_deviation" in r.message


def test_fast_moving_obstacle_leaves_a_margin_the_certificate_can_prove(line3d):
    # crossing the path at 6 m/s: h can fall by 1.5 mm between two certificate samples from the
    # obstacle's motion alone, so the tightening has to be larger than its default 2 mm / 2
    safe = SafeSet(avoid=[Moving(Sphere([0.5, 3.0, 0.0], 0.05), [0.0, -6.0, 0.0])])
    problem = Problem(line3d, safe)
    assert problem.delta > 2 * 6.0 * line3d.tau / 4000
    r = solve(problem, method="exact")
    assert r.certified
    assert independent_min_h(r, safe) >= 0


def test_sqp_iterates_that_return_to_an_earlier_one_stop_as_a_cycle_and_converging_ones_do_not():
    from types import SimpleNamespace

    from cdmp.solvers.exact._oracle import _Oracle

    def stops(iterates):
        oracle = SimpleNamespace(_iterates=[])
        return [_Oracle._cycles(oracle, np.array(z, float)) for z in iterates]

    # four iterates, then the first again (to 1e-5 of steps of about 1): the line search's cycle
    cycle = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert stops(cycle + [[1e-5, 0]]) == [False] * 4 + [True]
    assert stops([[0, 0], [1, 0], [1e-5, 0]]) == [False, False, True]
    # a huge first step, then fast convergence: the iterates come close, but never back
    assert not any(stops([[0, 0], [646, 0], [646.77, 0], [646.49, 0], [646.46, 0], [646.4601, 0]]))
    # oscillating convergence towards 0: each iterate is nearer, none returns
    assert not any(stops([[(-0.5) ** k, 0] for k in range(25)]))


def test_sqp_stops_after_two_line_searches_that_ran_out_of_trials_and_not_after_one(line3d):
    from cdmp.solvers.exact._oracle import STALLS

    planner = Planner(Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])))
    planner._nlps.use(64)
    planner._nlps.set_points(Task(planner.problem, planner.R, planner.coarse), planner.coarse, 1.0)
    oracle = planner._nlps.oracle
    z = np.zeros(line3d.weights.size)

    def stops(searches):  # line searches of so many evaluations of g, each then its iteration's callback
        out = []
        for k, trials in enumerate(searches):
            for _ in range(trials):
                oracle.values(z)
            out.append(oracle._stop(z + k))  # distinct iterates: no cycle
        return out

    oracle.start(np.inf, trials=3)
    assert STALLS == 2 and stops([1, 3, 1, 2, 1, 3]) == [False] * 5 + [True] and oracle.stopped == "stall"
    # a solver without a limit on its line search (IPOPT) is never stopped by it
    oracle.start(np.inf)
    assert not any(stops([20] * 5))


def test_an_arm_planner_shares_the_nlps_of_its_terms_only():
    """A new planner of the same arm problem imposes the same terms and builds no NLP again; a
    problem whose obstacle stands elsewhere imposes other terms and gets NLPs of its own."""

    def planner(center):
        safe = JointSafeSet(toy_arm(), world=SafeSet(avoid=[Sphere(center, 0.05)]), blend=0.01)
        dmp = DMP(n_basis=20).fit(*min_jerk_demo([-1.0, -0.3, 0.8], [1.0, -0.3, 0.8], duration=1.0))
        return Planner(Problem(dmp, safe))

    first, again, elsewhere = planner([0.6, 0.0, 0.3]), planner([0.6, 0.0, 0.3]), planner([0.0, 0.6, 1.5])
    assert all(np.array_equal(a, b) for a, b in zip(first._nlps.kept, again._nlps.kept))
    assert again._nlps._terms is first._nlps._terms
    assert any(not np.array_equal(a, b) for a, b in zip(first._nlps.kept, elsewhere._nlps.kept))
    assert elsewhere._nlps._terms is not first._nlps._terms


@pytest.fixture
def fresh_compiling(tmp_path, monkeypatch):
    """A new process's state (nothing in memory), a cache folder of its own and a compiler
    allowed (the test session turns it off): ``fresh_compiling(setting)`` starts one."""
    import cdmp._cache as disk
    from cdmp.solvers.exact import _nlp

    def start(compile="1"):
        monkeypatch.setenv("CDMP_COMPILE", compile)
        monkeypatch.setenv("CDMP_CACHE", str(tmp_path / compile))
        monkeypatch.setattr(_nlp, "_SHARED", _nlp.RecentCache(8))
        monkeypatch.setattr(_nlp, "_SERIALIZED", _nlp.RecentCache(32))
        monkeypatch.setattr(disk, "_LOADED", {})
        monkeypatch.setattr(disk, "_COMPILING", {})
        return disk

    return start


def arm_problem():
    safe = JointSafeSet(toy_arm(), world=SafeSet(avoid=[Sphere([0.6, 0.0, 0.3], 0.05)]), blend=0.01)
    dmp = DMP(n_basis=20).fit(*min_jerk_demo([-1.0, -0.3, 0.8], [1.0, -0.3, 0.8], duration=1.0))
    return Problem(dmp, safe)


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_an_arm_planner_takes_its_compiled_point_functions_once_done_and_solves_exactly_the_same(
    fresh_compiling,
):
    """An arm's point functions of a term set are compiled in the background from its second
    plan on; the first plan after that takes them and finds, to the last bit, the perturbation
    that a planner that compiles nothing finds in its third plan. A new process (nothing in
    memory) loads the library of the term set it ends with when it imposes it."""
    problem = arm_problem()

    def three_plans(compile):
        disk = fresh_compiling(compile)
        planner = Planner(problem)
        planner.solve(warm=False)
        assert not disk._COMPILING  # one plan: nothing compiled
        planner.solve(warm=False)
        assert disk.finish_compiling(timeout=120)
        assert not planner._nlps._terms.native  # taken by the next plan only
        return planner, planner.solve(warm=False)

    (plain, slow), (fast, quick) = three_plans("0"), three_plans("1")
    assert fast._nlps._terms.native and not plain._nlps._terms.native and slow.certified
    assert np.array_equal(slow.zeta, quick.zeta)
    fresh_compiling("1")  # a new process, the library on disk
    again = Planner(problem)
    again.solve(warm=False)
    assert again._nlps._terms.native


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_an_arm_term_set_planned_again_by_a_later_process_is_compiled(fresh_compiling):
    """Each ``cdmp solve`` is a new process with one plan: a later process that plans with a term
    set an earlier one used has it compiled (one compiler at a time), until the processes plan
    on compiled functions only, and find the same perturbation to the last bit; the first
    process compiles nothing."""
    problem = arm_problem()
    disk = fresh_compiling("1")
    first = Planner(problem).solve(warm=False)
    assert first.certified and not disk._COMPILING  # one plan in all
    compilers = 0
    for _ in range(4):
        disk = fresh_compiling("1")  # a later process, the same cache folder
        planner = Planner(problem)
        result = planner.solve(warm=False)
        assert np.array_equal(result.zeta, first.zeta)
        if not disk._COMPILING:
            break
        compilers += 1
        assert disk.finish_compiling(timeout=120)
    assert compilers >= 1 and planner._nlps._terms.native and not disk._COMPILING


def test_a_point_planner_never_compiles(line3d, fresh_compiling):
    disk = fresh_compiling("1")
    planner = Planner(Problem(line3d, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)])))
    for _ in range(3):
        assert planner.solve(warm=False).certified
    assert not disk._COMPILING and not planner._nlps._terms.native


# ------------------------------------------------------------------ screened dense checks


def test_screened_dense_checks_find_the_points_and_values_of_h_evaluated_everywhere(monkeypatch):
    """An arm's dense check evaluates h only where it may be below the level the loop reads; the
    violated points, their margins, and h there are those of h at every grid point."""
    safe = JointSafeSet(toy_arm(), world=SafeSet(avoid=[Sphere([0.6, 0.0, 0.3], 0.05)]), blend=0.01)
    dmp = DMP(n_basis=20).fit(*min_jerk_demo([-1.0, -0.3, 0.8], [1.0, -0.3, 0.8], duration=1.0))
    problem = Problem(dmp, safe)
    planner = Planner(problem)
    rng = np.random.default_rng(0)
    for Z in (np.zeros_like(dmp.weights), rng.normal(0.0, 2.0, dmp.weights.shape)):
        task = Task(problem, planner.R, planner.coarse)
        screened, h = task.margins(Z)
        with monkeypatch.context() as m:
            m.setattr(_exchange, "first_stride", lambda safe_set: 1)
            everywhere, h_all = task.margins(Z)
            nominal = Task(problem, planner.R, planner.coarse).nominal_check
        low = h_all < 0.5 * problem.delta
        assert low.any()  # the nominal motion passes through the obstacle
        np.testing.assert_array_equal(h[low], h_all[low])
        assert np.all(h[~low] >= 0.5 * problem.delta) and np.all(h <= h_all + 1e-12)
        np.testing.assert_array_equal(screened < 0, everywhere < 0)
        np.testing.assert_array_equal(screened[screened < 0], everywhere[everywhere < 0])
        assert violated_points(screened, per_run=8) == violated_points(everywhere, per_run=8)
    # the nominal check reads h exactly below delta / 2, for the seeds and the order of starts,
    # and the detours' h exactly below 2 delta; `blocked` is that of h evaluated everywhere
    for h_screened, level in ((task.nominal_check[1], 0.5), (task.nominal_h, 2.0)):
        low = nominal[1] < level * problem.delta
        np.testing.assert_array_equal(h_screened[low], nominal[1][low])
        assert np.all(h_screened[~low] >= level * problem.delta)
    assert task.blocked == path_is_blocked(problem, planner.R, task.nominal, nominal[1])


# generated scenes of thin workspaces with a ball on the path (bench_suite.py): the goal, the
# demonstration's duration and lift, the ball, the workspace box and gamma. From the nominal motion
# SQP stalls and IPOPT cycles or runs out of iterations; collocation certified both
THIN_WORKSPACES = {
    # --seed 7, 012: the ceiling is below the demonstrated lift and the ball just under it. Down
    # meets the ball, sideways stays above the ceiling: only a detour both down and sideways
    # clears it (the first one, turned towards the others)
    "down and sideways": (
        (0.692, 1.0055, 0.0514),
        ([0.2467, -0.0029, 0.0096], 0.025),
        ([0.3461, 0, 0], [0.5461, 0.4, 0.0347]),
        23.64,
    ),
    # --seed 13, 021: the lift (3.2 cm) is above the ceiling (1.2 cm with the margin) and the ball
    # taller than the workspace: the motion must come down and pass beside it, which no detour of
    # one direction and one amplitude does
    "inside first": (
        (0.5796, 1.5946, 0.0317),
        ([0.3139, -0.0051, 0.0012], 0.0207),
        ([0.2898, 0, 0], [0.4898, 0.4, 0.0166]),
        16.32,
    ),
    # --seed 51, 073: a ball in a workspace 7.6 cm thin; every start stalls on the 31 points of the
    # initial grid (SQP's line searches, IPOPT's iteration limit), and the nominal motion's SQP
    # certifies on 63 (collocation did not certify it)
    "denser grid": (
        (0.976077, 0.986588, 0.050342),
        ([0.668754, -0.002794, 0.007283], 0.028288),
        ([0.488038, 0, 0], [0.688038, 0.4, 0.038116]),
        24.109455,
    ),
}


def _thin_workspace(scene):
    (goal, duration, lift), ball, box, gamma = THIN_WORKSPACES[scene]
    dmp = DMP().fit(*min_jerk_demo([0, 0, 0], [goal, 0, 0], duration=duration, lift=[0, 0, lift]))
    return Problem(dmp, SafeSet(avoid=[Sphere(*ball)], stay_inside=[Box(*box)], margin=0.005), gamma=gamma)


def test_where_no_start_certifies_on_the_initial_grid_the_starts_are_tried_again_on_a_denser_one():
    result = solve(_thin_workspace("denser grid"))
    assert result.certified, result.message
    assert result.solver["start_used"].endswith(", on 63 points")  # only after every start failed
    assert result.solver["starts"] > 8  # those of the first grid are counted, and their time
    assert result.timing["total_s"] == pytest.approx(
        sum(result.timing[k] for k in ("build_s", "solve_s", "certify_s"))
    )


def test_a_retry_on_the_denser_grid_that_the_time_limit_stops_says_that_the_limit_was_reached():
    import time

    # a ball that fills a tunnel: no start can certify, and the best motion goes through it
    dmp = DMP().fit(*min_jerk_demo([0, 0, 0], [1, 0, 0]))
    safe = SafeSet(avoid=[Sphere([0.5, 0, 0], 0.05)], stay_inside=[Box([0.5, 0, 0], [0.7, 0.04, 0.04])])
    planner = Planner(Problem(dmp, safe), time_limit=0.3, retry_denser=False)
    first = planner.solve()
    assert not first.certified and first.certificate.lower_bound < 0
    first.status, first.message, first.solver["status"] = (
        "solver_failed",
        "the best attempt",
        "iteration_limit",
    )
    planner.retry_denser = True
    task = Task(planner.problem, planner.R, planner.coarse)
    out = planner._denser(task, first, time.perf_counter() + 0.2, 7.0)
    assert not out.certified and out.solver["status"] == "time_limit"
    assert out.message.startswith("time limit of 7 s reached after") and out.message.endswith(
        "the best attempt"
    )
    assert out.solver["starts"] > 1


@pytest.mark.parametrize("scene", ["down and sideways", "inside first"])
def test_a_path_through_a_thin_workspace_past_a_ball_is_certified_from_the_motion_inside_it_first(scene):
    result = solve(_thin_workspace(scene))
    assert result.certified, result.message
    assert result.solver["start_used"].startswith("inside first")


@pytest.mark.parametrize(("scene", "detours"), [("down and sideways", True), ("inside first", False)])
def test_a_detour_turned_towards_the_others_clears_a_ceiling_above_a_ball_but_not_a_ball_taller_than_the_workspace(
    scene, detours
):
    from cdmp.solvers.shared import _perpendicular_directions, _turned, _worst_violation, initial_guesses

    problem = _thin_workspace(scene)
    R = Planner(problem).R
    guesses = list(initial_guesses(problem, R))
    assert (len(guesses) > 1) == detours  # the first is the nominal motion itself
    if detours:  # none of the directions clears alone: the detours are the turned ones
        worst = _worst_violation(problem, R)
        turned = _turned(np.asarray(_perpendicular_directions(worst.v[worst.worst], worst.grad)))
        fit = np.linalg.lstsq(R.Phi, np.ones(len(R.t)), rcond=None)[0]  # any fit: only u is compared
        u = guesses[1].T @ fit
        assert np.isclose(np.max(np.abs(turned @ u)) / np.linalg.norm(u), 1.0)


def test_a_nominal_motion_safe_inside_the_tightening_is_returned_as_it_is():
    # the straight reach passes 0.5 mm under a ball, less than the NLP's tightening (2.8 mm):
    # the NLP would perturb it (cost 3180), but its certificate proves it as it is
    dmp = DMP().fit(*min_jerk_demo([0, 0, 0], [1, 0, 0]))
    problem = Problem(dmp, SafeSet(avoid=[Sphere([0.5, 0, 0.1005], 0.1)]))
    assert 0 < 0.0005 < 0.5 * problem.delta
    result = solve(problem)
    assert result.certified and result.solver["start_used"] == "nominal, as demonstrated"
    assert not np.any(result.zeta) and result.solver["iterations"] == 0 and result.solver["success"]
    assert 0 < result.certificate.lower_bound <= result.certificate.min_h < 0.5 * problem.delta
    # a limit the nominal motion breaks leaves it to the NLP
    fast = float(np.linalg.norm(dmp.rollout()[2], axis=1).max())
    limited = Problem(dmp, problem.safe_set, limits=Limits(max_speed=0.9 * fast))
    assert solve(limited).solver["start_used"] != "nominal, as demonstrated"


def test_a_one_dimensional_motion_blocked_by_a_ball_is_not_certified_without_a_crash():
    """A motion in one coordinate has no direction perpendicular to it for a detour, so the
    detours' turned directions are none (they were built from an empty set and raised): a ball
    across a 1-D reach cannot be passed, and the result says so."""
    dmp = DMP(n_basis=10).fit(*min_jerk_demo(np.array([0.0]), np.array([1.0]), duration=1.0))
    result = solve(Problem(dmp, SafeSet(avoid=[Sphere([0.5], 0.1)])))
    assert not result.certified and result.status in ("infeasible", "solver_failed")
