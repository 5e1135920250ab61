"""Shared test fixtures: minimum-jerk demonstrations and DMPs fitted to them.

Other test files may import the plain functions directly (``from conftest import min_jerk_demo``).
"""

import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cdmp import DMP
from cdmp.dmp import forcing_features, phase


@pytest.fixture(autouse=True, scope="session")
def private_cache(tmp_path_factory):
    """The cache on disk of this test session (and of the processes it starts), not the user's;
    no point function compiled in the background (a compiler finishing mid-test would change which
    functions a later solve evaluates: the tests of compiling ask for it)."""
    os.environ["CDMP_CACHE"] = str(tmp_path_factory.mktemp("cdmp-cache"))
    os.environ["CDMP_COMPILE"] = "0"


def min_jerk_profile(u):
    """Minimum-jerk blend ``10 u^3 - 15 u^4 + 6 u^5`` from 0 to 1 on ``u`` in [0, 1]; shape of ``u``.

    Velocity and acceleration vanish at both ends.
    """
    u = np.asarray(u, dtype=float)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def bump_profile(u):
    """Smooth bump ``64 u^3 (1 - u)^3``: 0 at both ends with zero velocity and acceleration, 1 at
    ``u = 1/2``; shape of ``u``."""
    u = np.asarray(u, dtype=float)
    return 64.0 * u**3 * (1.0 - u) ** 3


def lift_direction(start, goal):
    """Unit vector orthogonal to ``goal - start`` (shape (d,), d >= 2): the last axis in 3-D and
    above, the +90 degree rotation of the motion direction in 2-D."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    u = (goal - start) / np.linalg.norm(goal - start)
    if u.size == 2:
        return np.array([-u[1], u[0]])
    e = np.zeros(u.size)
    e[-1] = 1.0
    e -= (e @ u) * u
    if np.linalg.norm(e) < 1e-9:  # motion along the last axis: lift along the first
        e = np.zeros(u.size)
        e[0] = 1.0
        e -= (e @ u) * u
    return e / np.linalg.norm(e)


def min_jerk_demo(start, goal, duration=1.0, n=201, lift=0.0):
    """A minimum-jerk demonstration from ``start`` to ``goal``, optionally lifted sideways.

    ``y(t) = start + (goal - start) mj(t / duration) + lift bump(t / duration)``, which starts and
    ends at rest.

    Parameters
    ----------
    start, goal : array, shape (d,)
    duration : float
    n : int
        Number of samples, uniform in ``[0, duration]``.
    lift : float or array, shape (d,)
        Peak sideways offset at mid-motion: a vector, or a length along :func:`lift_direction`
        (a scalar lift in 1-D offsets along the only axis).

    Returns
    -------
    T : array, shape (n,)
    Y : array, shape (n, d)
    """
    start, goal = np.asarray(start, float).reshape(-1), np.asarray(goal, float).reshape(-1)
    lift = np.asarray(lift, dtype=float)
    if lift.ndim == 0:
        direction = np.ones(1) if start.size == 1 else lift_direction(start, goal)
        lift = float(lift) * direction
    T = np.linspace(0.0, duration, n)
    u = T / duration
    Y = start + (goal - start) * min_jerk_profile(u)[:, None] + lift * bump_profile(u)[:, None]
    return T, Y


def min_jerk_arc(start, goal, lift=0.0, n=200, duration=1.0):
    """A minimum-jerk demonstration from ``start`` to ``goal`` whose last coordinate is raised by
    ``lift sin(pi mj(t / duration))`` (``mj`` the :func:`min_jerk_profile`): T (n,), Y (n, d)."""
    T = np.linspace(0.0, duration, n)
    s = min_jerk_profile(T / duration)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    Y = start + s[:, None] * (goal - start)
    if lift:
        Y[:, -1] += lift * np.sin(np.pi * s)
    return T, Y


def reference_motion(dmp, t_eval, yd0=None, rtol=1e-11):
    """The DMP's ODE (canonical system in closed form) integrated independently of cdmp's RK4, by
    scipy's DOP853: position and velocity at ``t_eval`` (n,), shapes (n, d)."""
    d = dmp.n_dims

    def rhs(t, x):
        e, z = x[:d], x[d:]
        f = forcing_features(phase([t], dmp.alpha_s, dmp.tau), dmp.centers, dmp.widths)[0] @ dmp.weights
        return np.concatenate([z, dmp.alpha_z * (-dmp.beta_z * e - z) + f]) / dmp.tau

    z0 = np.zeros(d) if yd0 is None else dmp.tau * np.asarray(yd0)
    sol = solve_ivp(
        rhs,
        (0, t_eval[-1]),
        np.concatenate([dmp.y0 - dmp.goal, z0]),
        method="DOP853",
        t_eval=t_eval,
        rtol=rtol,
        atol=1e-2 * rtol,
    )
    return sol.y[:d].T + dmp.goal, sol.y[d:].T / dmp.tau


def write_joint_scene(folder, scenario, T, Q, header=None):
    """``scene.yaml`` in ``folder`` holding ``scenario``, and its demonstration ``joints.csv``:
    ``t`` then the columns of ``Q`` (n, k) under ``header`` (default ``q1, q2, ...``). Returns the
    scene's path."""
    import yaml

    header = [f"q{j + 1}" for j in range(Q.shape[1])] if header is None else list(header)
    np.savetxt(
        folder / "joints.csv",
        np.column_stack([T, Q]),
        delimiter=",",
        header=",".join(["t", *header]),
        comments="",
    )
    path = folder / "scene.yaml"
    path.write_text(yaml.safe_dump(scenario))
    return path


def nominal_min_h(problem, samples_per_tau=1000):
    """The smallest ``h`` of the problem's nominal motion over its horizon."""
    t, y = problem.dmp.rollout(problem.t_end, samples_per_tau)[:2]
    return float(problem.safe_set.h(y, t).min())


@pytest.fixture
def demo_2d():
    """2-D demonstration (T (201,), Y (201, 2)) from (0, 0) to (1, 0) lifted by 0.3, 1 s long."""
    return min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=1.0, n=201, lift=0.3)


@pytest.fixture
def demo_3d():
    """3-D demonstration (T (201,), Y (201, 3)) from (0, 0, 0) to (0.6, 0.4, 0) lifted 0.2 along
    z, 2 s long."""
    return min_jerk_demo([0.0, 0.0, 0.0], [0.6, 0.4, 0.0], duration=2.0, n=201, lift=0.2)


@pytest.fixture
def dmp_2d(demo_2d):
    """``DMP()`` fitted to :func:`demo_2d`."""
    return DMP().fit(*demo_2d)


@pytest.fixture
def dmp_3d(demo_3d):
    """``DMP()`` fitted to :func:`demo_3d`."""
    return DMP().fit(*demo_3d)
