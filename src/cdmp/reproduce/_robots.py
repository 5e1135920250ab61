"""The robot experiments of ``cdmp reproduce``: the plain joint-space DMP, the CBF-QP filter on
the same sphere model and the CDMP, each replayed on the arm's real meshes by MuJoCo.

A robot experiment's row is the point experiments' row (:func:`~cdmp.reproduce._runs.measure`:
``h`` of the joint safe set, the goal error in rad, ``deviation`` the discrete Fréchet distance
to the demonstration in joint space, in rad) and the MuJoCo check of the motion at 1 kHz:

* ``min_distance`` (m, capped at the check's ``distmax``, 0.1 m) and ``closest`` (the geom pair,
  at ``t_closest``; none at the cap), ``min_obstacle_distance``, ``min_self_distance``;
* ``joint_limit_violation`` (rad, 0 inside the model's limits);
* ``clear`` -- no mesh touched and inside the limits; for a CDMP also its execution under
  computed torque (``executed_min_distance``, ``tracking_error_max``), as ``cdmp solve`` checks it,
  which withdraws a certificate that MuJoCo contradicts;
* ``check_s`` -- the time of that check.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import time

from ._runs import run_cbf, run_cdmp, run_plain


def robots_missing():
    """The packages the robot experiments need that are not installed: the ``robots`` extra's, and
    robosuite for the Gen3's model files (empty when they can run)."""
    missing = [name for name in ("mujoco", "trimesh", "robosuite") if importlib.util.find_spec(name) is None]
    try:  # a data distribution (cmeel), with no module to find
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        missing.append("example-robot-data")
    return missing


def _check_fields(check, seconds):
    # at the cap every pair is at least that far: no pair is the closest
    where = check["where"] if check["min_distance"] < check["distmax"] else None
    return {
        "min_distance": check["min_distance"],
        "closest": " / ".join(where["geoms"]) if where else None,
        "t_closest": where["t"] if where else None,
        "min_obstacle_distance": check["min_obstacle_distance"],
        "min_self_distance": check["min_self_distance"],
        "joint_limit_violation": check["joint_limit_violation"],
        "clear": bool(check["ok"]),
        "check_s": seconds,
        "executed_min_distance": None,
        "tracking_error_max": None,
    }


def replayed(scene, motion):
    """``motion`` (a baseline's) with the MuJoCo replay of its samples on the real meshes."""
    from ..robots.mujoco_check import check_motion, world_obstacles

    t0 = time.perf_counter()
    obstacles = world_obstacles(scene.problem.safe_set.world)[0]
    check = check_motion(scene.scenario.robot, motion.trace.t, motion.trace.y, obstacles)
    motion.row.update(_check_fields(check, time.perf_counter() - t0))
    return motion


def run_robot_cdmp(scene):
    """The CDMP solved as ``cdmp solve`` does it, with its MuJoCo check (replay and execution)."""
    motion = run_cdmp(scene)
    check = motion.result.mujoco_check
    motion.row.update(
        _check_fields(check, motion.result.timing["mujoco_check_s"]),
        executed_min_distance=check["executed"]["min_distance"],
        tracking_error_max=check["executed"]["tracking_error_max"],
    )
    return motion


def robot_tasks(scene):
    """(label, task returning a Motion) of every method on a robot scene."""
    return [
        ("plain joint-space DMP", lambda: replayed(scene, run_plain(scene))),
        ("CBF-QP filter", lambda: replayed(scene, run_cbf(scene))),
        ("CDMP exact", lambda: run_robot_cdmp(scene)),
    ]
