"""What every solver shares: the time limit of a solve, and one BLAS thread while it runs."""

import time

import numpy as np
import pytest
from conftest import min_jerk_demo

from cdmp import DMP, Box, Limits, Problem, SafeSet, Sphere, solve
from cdmp.solvers import collocation
from cdmp.solvers.exact import Planner

SLACK = 0.2
"""The time limit is honoured to within 20 %, plus 50 ms for the certificate of the last attempt."""


@pytest.fixture(scope="module")
def unsolvable():
    """A ball on a 1 m reach with a speed limit of 0.3 m/s, which the motion cannot keep and still
    reach its goal in time: without a time limit, both methods try every start (7-13 s)."""
    dmp = DMP().fit(*min_jerk_demo([0, 0, 0], [1, 0, 0], lift=0.05))
    return Problem(dmp, SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)]), limits=Limits(max_speed=0.3))


def assert_stopped_by_the_time_limit(result, limit, wall):
    assert result.status == "solver_failed" and not result.certified
    assert f"time limit of {limit:g} s reached" in result.message
    # nothing stops CasADi while it builds the collocation NLP (0.2 s for 50 points on an idle
    # machine, 1.7 s on a loaded one): a build past the limit is followed by one short attempt
    build = result.timing["build_s"]
    assert result.timing["total_s"] <= max((1 + SLACK) * limit, build + SLACK * limit) + 0.05
    assert wall < 5 * limit + result.timing["build_s"]  # a sanity bound on the whole call, not a timing test


@pytest.mark.parametrize("method", ["exact", "collocation"])
def test_an_unsolvable_scene_stops_at_its_time_limit_with_solver_failed(unsolvable, method):
    t0 = time.perf_counter()
    result = solve(unsolvable, method=method, time_limit=1.0)
    assert_stopped_by_the_time_limit(result, 1.0, time.perf_counter() - t0)


def test_collocation_whose_build_takes_the_whole_limit_runs_no_ipopt(unsolvable, monkeypatch):
    def ipopt(*_):
        raise AssertionError("IPOPT ran after the build had taken the whole time limit")

    monkeypatch.setattr(collocation._Transcription, "run", ipopt)
    result = solve(unsolvable, method="collocation", time_limit=1e-3)
    assert result.timing["build_s"] > 1e-3  # building 50 nodes takes longer than the limit
    assert result.status == "solver_failed" and not result.certified
    assert "time limit of 0.001 s reached" in result.message and result.solver["starts"] == 1


def test_a_planner_solve_takes_its_own_time_limit_over_the_planner_s(unsolvable):
    planner = Planner(unsolvable, time_limit=100.0)
    t0 = time.perf_counter()
    result = planner.solve(time_limit=0.5)
    assert_stopped_by_the_time_limit(result, 0.5, time.perf_counter() - t0)


def test_a_solvable_scene_is_certified_well_within_the_default_time_limit(unsolvable):
    problem = Problem(unsolvable.dmp, unsolvable.safe_set)
    result = solve(problem)
    assert result.certified and "time limit" not in result.message


@pytest.mark.parametrize("method", ["exact", "collocation"])
@pytest.mark.parametrize("bad", [0.0, -1.0, np.inf, np.nan, "1 s"])
def test_a_time_limit_that_is_not_a_positive_number_of_seconds_is_refused(unsolvable, method, bad):
    with pytest.raises(ValueError, match="time_limit must be a number of seconds > 0"):
        solve(unsolvable, method=method, time_limit=bad)


def test_the_solvers_blas_context_runs_numpy_s_openblas_on_one_thread_and_restores_it(unsolvable):
    from cdmp.solvers import shared

    threads = shared._numpy_openblas()
    if threads is None:
        pytest.skip("this NumPy does not bundle OpenBLAS")
    get, put = threads
    put(2)
    seen = []
    with shared.one_blas_thread(unsolvable):
        seen.append(get())
    assert seen == [1] and get() == 2


@pytest.mark.parametrize(("stretch", "worst"), [((100, 150), 120), ((0, 40), 3), ((2900, None), 2990)])
def test_the_worst_violation_lies_in_the_violated_stretch_around_the_smallest_h(unsolvable, stretch, worst):
    from cdmp.solvers.shared import _worst_violation

    R = Planner(unsolvable).R
    nominal = R.motion(unsolvable.dmp.y0, unsolvable.dmp.goal, unsolvable.dmp.weights)
    h = np.ones(len(R.t))
    h[500:520] = -0.5  # violated elsewhere, but less
    h[slice(*stretch)] = -0.1
    h[worst] = -1.0
    found = _worst_violation(unsolvable, R, nominal, h)
    last = len(h) - 1 if stretch[1] is None else stretch[1] - 1
    assert (found.worst, found.first, found.last) == (worst, stretch[0], last)
    assert _worst_violation(unsolvable, R, nominal, h) is found  # kept for the same task


def _attempts(statuses):
    """An ``attempt`` for :func:`first_certified` whose starts end certified with ``statuses`` (by
    start name), and the list of the starts it was called on."""
    from types import SimpleNamespace

    tried = []

    def attempt(start):
        tried.append(start.name)
        status = statuses[start.name]
        return SimpleNamespace(
            certified=True,
            solver={"status": status, "success": status == "success", "iterations": 1},
            certificate=SimpleNamespace(lower_bound=0.01),
            timing={"build_s": 0.0, "certify_s": 0.0},
        )

    return attempt, tried


@pytest.mark.parametrize(
    ("first", "settles"),
    [
        ("success", True),
        ("relaxed", True),
        ("iteration_limit", True),
        ("left_box", False),
        ("infeasible", False),
    ],
)
def test_the_search_stops_at_the_first_certified_motion_whose_solver_converged_or_ran_out_of_iterations(
    first, settles
):
    # a later start whose solver converged was as perturbed or more on the generated scenes
    # measured (first_certified's docstring); a step that left the bounds on zeta is no such motion
    from cdmp.solvers.shared import Start, first_certified

    attempt, names = _attempts({"nominal": first, "detour 1": "success"})
    starts = [Start("nominal", None), Start("detour 1", None)]
    used = first_certified(starts, attempt, time.perf_counter())
    assert names == (["nominal"] if settles else ["nominal", "detour 1"])
    assert used.solver["start_used"] == ("nominal" if settles else "detour 1")


def test_a_certified_motion_whose_solver_left_the_box_is_returned_if_no_later_start_settles():
    from cdmp.solvers.shared import Start, first_certified

    attempt, names = _attempts({"nominal": "left_box", "detour 1": "failed"})
    used = first_certified([Start("nominal", None), Start("detour 1", None)], attempt, time.perf_counter())
    assert names == ["nominal", "detour 1"] and used.solver["start_used"] == "nominal"


def test_no_start_is_made_once_the_time_limit_has_passed():
    # making a start can take long (an arm's detours: 0.2 s past a 1 s limit); the deadline is
    # checked before the next one is made, not only before it is tried
    from cdmp.solvers.shared import Start, first_certified

    attempt, names = _attempts({"nominal": "iteration_limit", "detour 1": "success"})
    made = []

    def starts():
        for name in ("nominal", "detour 1"):
            made.append(name)
            yield Start(name, None)

    used = first_certified(starts(), attempt, time.perf_counter(), deadline=time.perf_counter())
    assert made == names == ["nominal"]
    assert used.solver["start_used"] == "nominal"


def test_a_result_not_certified_says_when_the_demonstration_itself_breaks_the_limits(unsolvable):
    result = solve(unsolvable, time_limit=1.0)
    assert not result.certified
    assert "the demonstrated motion itself breaks the limits (max_speed is exceeded by" in result.message
    assert "\n" not in result.message


def test_a_result_not_certified_within_limits_the_demonstration_keeps_gives_no_such_hint():
    dmp = DMP().fit(*min_jerk_demo([0, 0, 0], [1, 0, 0], lift=0.05))
    fast = float(np.abs(dmp.rollout()[2]).max())
    # a ball on the path that a motion within 1 cm of the nominal one cannot pass: nothing
    # certifies, and the nominal motion keeps its speed limit
    problem = Problem(
        dmp,
        SafeSet(avoid=[Sphere([0.5, 0, 0.04], 0.1)]),
        epsilon=0.01,
        limits=Limits(max_speed=2 * fast),
    )
    result = solve(problem, time_limit=1.0)
    assert not result.certified
    assert "demonstrated motion itself" not in result.message


def test_a_2d_path_blocked_by_a_wall_across_the_whole_workspace_ends_uncertified_without_an_error():
    # the wall's gradient is along the motion and its two sideways detours are opposite each other,
    # so neither clears and no direction is left to turn towards the other
    dmp = DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0]))
    safe = SafeSet(avoid=[Box([0.5, 0.0], [0.05, 1.0])], stay_inside=[Box([0.5, 0.0], [0.8, 0.5])])
    result = solve(Problem(dmp, safe), time_limit=2.0)
    assert not result.certified
