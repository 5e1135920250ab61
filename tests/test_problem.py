"""Problem: what is asked, checked at its constructor, with derived values that follow the task."""

import numpy as np
import pytest
from conftest import min_jerk_demo

from cdmp import DMP, FieldError, Limits, Moving, Problem, SafeSet, Sphere, ViaPoint


@pytest.fixture(scope="module")
def reach():
    return DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0]))


SAFE = SafeSet(avoid=[Sphere([0.5, 0.3], 0.05)])


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"gamma": -1.0}, "gamma"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"limits": Limits(max_speed=[1.0, 2.0, 3.0])}, "limits.max_speed"),
        ({"limits": Limits(max_acceleration=-1.0)}, "limits.max_acceleration"),
        ({"t_end": 0.5}, "t_end"),
        (
            {"via_points": [ViaPoint(0.5, np.zeros(2), 0.01), ViaPoint(9.0, np.zeros(2), 0.01)]},
            "via_points[1].t",
        ),
    ],
)
def test_a_bad_argument_is_named_by_the_error_as_data(reach, kwargs, field):
    with pytest.raises(FieldError) as info:
        Problem(reach, SAFE, **kwargs)
    assert info.value.field == field and str(info.value) == f"{field} {info.value.detail}"


def test_a_start_or_goal_outside_the_safe_set_is_named(reach):
    with pytest.raises(FieldError) as info:
        Problem(reach.with_task(goal=[0.5, 0.3]), SAFE)
    assert info.value.field == "goal" and "not in the safe set" in info.value.detail
    with pytest.raises(FieldError) as info:
        Problem(reach.with_task(y0=[0.5, 0.28]), SAFE)
    assert info.value.field == "start"


def test_a_goal_that_a_moving_shape_covers_when_the_motion_ends_is_named_with_that_time(reach):
    # clear of the goal at t = 0 by 0.25, on it at t_end = 3 s
    safe = SafeSet(avoid=[Moving(Sphere([1.0, 0.3], 0.05), [0.0, -0.1])])
    with pytest.raises(FieldError) as info:
        Problem(reach, safe)
    assert info.value.field == "goal"
    assert info.value.detail.startswith("[1.0, 0.0] is not in the safe set at t_end = 3 s (h = -0.05")
    # a static safe set's refusal names no time
    with pytest.raises(FieldError) as info:
        Problem(reach.with_task(goal=[0.5, 0.3]), SAFE)
    assert " at t_end" not in info.value.detail


def test_shape_and_safe_set_errors_carry_their_field():
    with pytest.raises(FieldError) as info:
        Sphere([0.0, 0.0], -1.0)
    assert info.value.field == "radius"
    with pytest.raises(FieldError) as info:
        SafeSet(avoid=[Sphere([0.0, 0.0], 1.0)], margin=-1.0)
    assert info.value.field == "margin"
    with pytest.raises(FieldError) as info:
        DMP(alpha_z=0.0)
    assert info.value.field == "alpha_z"


def test_a_problem_for_another_task_keeps_what_was_asked_and_derives_the_rest(reach):
    # the new goal is 1 mm from a ball: the default delta is capped at half its h there
    safe = SafeSet(avoid=[Sphere([1.1, 0.0], 0.05)])
    asked = Problem(reach, safe, tighten=3e-3)
    assert asked.with_task(goal=[1.049, 0.0]).delta == asked.delta == 3e-3
    default = Problem(reach, safe)
    near = default.with_task(goal=[1.049, 0.0])
    assert default.tighten is None and near.tighten is None
    assert near.delta == pytest.approx(0.5e-3) and near.delta < default.delta
    assert near.goal_tol == pytest.approx(1e-3 * near.scale)
