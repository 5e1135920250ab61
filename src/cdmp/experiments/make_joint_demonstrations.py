"""Write the joint demonstrations of the robot experiments as CSV files (``t,q1,...,q7``, radians
in the model's joint order, seconds), deterministically.

A kinesthetic teaching record is stood in for by a smooth joint path through a few joint poses
chosen by hand (no inverse kinematics: each pose was set joint by joint, its tool point looked up
with the forward kinematics, and kept if it sat where the task needs it). The path is a cubic
spline through the poses at knots spaced by their joint distance, with zero slope at both ends,
and its parameter follows the rest-to-rest minimum-jerk profile of time, so the record starts and
ends at rest. No tremor is added: the experiments are about the arm's clearance, not the fit.

The drawing and the block stacking are the exceptions: a pen kept on a board and a gripper over a
stack are set by tool points, so their joint poses come from the library's inverse kinematics
(:class:`cdmp.robots.ik.ToolIK`, the one a scenario's Cartesian demonstration goes through): the
pose nearest the Panda's ready pose that puts the tool point on the target, 0.1 rad inside the
joint limits, each search started at the previous pose, so that the hand keeps pointing down and
the drawing's joint path is as smooth as the pen's. The stacking's path then goes through its
three poses like the others (:func:`block_stacking`), and its new goal, over the taller stack, is
printed for the scenario file.

Run ``python src/cdmp/experiments/make_joint_demonstrations.py`` to regenerate the files next to
this script.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cdmp.robots.ik import REST

HERE = Path(__file__).resolve().parent
GEN3_HOME = REST["kinova_gen3"]
"""Kinova's home pose of the Gen3 (tool forward at 0.43 m height)."""
GEN3_LOW = GEN3_HOME + [0.0, 0.5, 0.0, 0.6, 0.0, -0.3, 0.0]
"""The Gen3 leaning forward: the flange 0.66 m out at 0.32 m height, above the table."""

DEMONSTRATIONS = {
    # a reach across the table at flange height 0.32 m, base from -0.8 to 0.8 rad
    "gen3_wall_hop_joints.csv": (
        3.0,
        [GEN3_LOW + [-0.8, 0, 0, 0, 0, 0, 0], GEN3_LOW + [0.8, 0, 0, 0, 0, 0, 0]],
    ),
    # the knight lifted from its square, carried 0.1 m above the board and set down two squares on
    "gen3_chess_knight_joints.csv": (
        2.5,
        [
            GEN3_LOW + [-0.25, 0.15, 0, 0.25, 0, -0.1, 0],
            GEN3_LOW + [0.0, -0.05, 0, -0.05, 0, 0.1, 0],
            GEN3_LOW + [0.25, 0.15, 0, 0.25, 0, -0.1, 0],
        ],
    ),
    # a reach that stretches the elbow to -0.3 rad on the way (the limit is -0.07 rad)
    "panda_joint_limit_joints.csv": (
        2.0,
        [
            np.array([0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.785]),
            np.array([0.3, 0.3, 0.0, -0.3, 0.0, 1.2, 0.785]),
            np.array([0.6, -0.4, 0.0, -1.9, 0.0, 1.5, 0.785]),
        ],
    ),
    # a reach with the elbow at -1.69 rad at the end; the task asks for -2.69, which folds the arm
    "panda_self_collision_joints.csv": (
        2.0,
        [
            np.array([-0.1, -1.53, -1.05, -2.97, 1.18, 0.54, -0.16]),
            np.array([-0.19, -0.78, 0.01, -1.69, -1.49, 0.94, 0.21]),
        ],
    ),
}
"""File name -> (duration in s, the joint poses (7,) the path passes through, in order)."""

JOINT_MARGIN = 0.1
"""How far (rad) the IK's poses keep inside the Panda's joint limits."""
BOARD = {"center": np.array([0.45, 0.0, 0.30]), "half": np.array([0.10, 0.08]), "corner_radius": 0.02}
"""The rectangle the pen draws on the board z = 0.30 m, counter-clockwise seen from above, from the
middle of its near edge back to it."""
PEN = [0.0, 0.0, 0.1]
"""The pen's tip in the Panda's flange frame (m)."""


def rounded_rectangle(u, center, half, corner_radius):
    """The point at arc-length fraction ``u`` (n,) of the rounded rectangle; shape (n, 3)."""
    a, b = half - corner_radius
    hx, hy = half

    def line(p0, p1, n=200):
        return [np.asarray(p0) + (np.asarray(p1) - p0) * k / n for k in range(n)]

    def arc(c, start, n=60):
        angles = start + np.pi / 2 * np.arange(n) / n
        return list(np.asarray(c) + corner_radius * np.column_stack([np.cos(angles), np.sin(angles)]))

    points = np.array(
        line([-hx, 0.0], [-hx, -b])
        + arc([-a, -b], np.pi)
        + line([-a, -hy], [a, -hy])
        + arc([a, -b], 1.5 * np.pi)
        + line([hx, -b], [hx, b])
        + arc([a, b], 0.0)
        + line([a, hy], [-a, hy])
        + arc([-a, b], 0.5 * np.pi)
        + line([-hx, b], [-hx, 0.0])
        + [np.array([-hx, 0.0])]
    )
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    xy = np.column_stack([np.interp(u * s[-1], s, points[:, i]) for i in range(2)])
    return np.column_stack([center[:2] + xy, np.full(len(u), center[2])])


def drawing(duration=4.0, rate=100.0):
    """The Panda drawing the board's rectangle with the pen: ``t`` (n,), ``q`` (n, 7) and the IK's
    largest tool-point error (m)."""
    from cdmp.robots import load_robot
    from cdmp.robots.ik import ToolIK

    t = np.linspace(0.0, duration, int(round(duration * rate)) + 1)
    targets = rounded_rectangle(minimum_jerk(t / duration), **BOARD)
    path = ToolIK(load_robot("panda", tool=PEN), joint_margin=JOINT_MARGIN).solve(targets)
    return t, path.q, path.max_error


STACKING = {
    "pick": [0.5, -0.25, 0.26],
    "over": [0.5, 0.0, 0.36],
    "place": [0.5, 0.25, 0.35],
    "new_place": [0.5, 0.25, 0.40],
}
"""The Panda's hand (``panda_hand_tcp``, between the fingertips) in the block stacking, base frame
(m): the block picked from the table (top at 0.2 m), carried over the middle of the table, and
placed 5 cm above a stack of two 5 cm blocks (top at 0.30 m); in the new scene the stack has
three (top at 0.35 m), so the new goal is 5 cm higher."""


def block_stacking(duration=2.5):
    """The Panda's taught pick and place: ``t`` (n,), ``q`` (n, 7), and the new goal (7,)."""
    from cdmp.robots import load_robot
    from cdmp.robots.ik import ToolIK

    targets = [STACKING[k] for k in ("pick", "over", "place", "new_place")]
    poses = ToolIK(load_robot("panda"), joint_margin=JOINT_MARGIN).solve(targets).q
    return *joint_path(poses[:3], duration), poses[3]


def minimum_jerk(u):
    """Rest-to-rest profile ``10 u^3 - 15 u^4 + 6 u^5`` of ``u`` in [0, 1]."""
    return u**3 * (10 - 15 * u + 6 * u**2)


def joint_path(poses, duration, rate=100.0):
    """The demonstration through ``poses``: ``t`` (n,) at ``rate`` Hz, ``q`` (n, 7)."""
    from scipy.interpolate import CubicSpline

    poses = np.asarray(poses, float)
    knots = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(poses, axis=0), axis=1))]
    path = CubicSpline(knots / knots[-1], poses, axis=0, bc_type="clamped")
    t = np.linspace(0.0, duration, int(round(duration * rate)) + 1)
    return t, path(minimum_jerk(t / duration))


def write(name, t, q):
    header = "t," + ",".join(f"q{j + 1}" for j in range(q.shape[1]))
    np.savetxt(
        HERE / name,
        np.column_stack([t, q]),
        delimiter=",",
        header=header,
        comments="",
        fmt=["%.3f"] + ["%.6f"] * q.shape[1],
    )
    print(HERE / name)


def main():
    for name, (duration, poses) in DEMONSTRATIONS.items():
        write(name, *joint_path(poses, duration))
    t, q, error = drawing()
    write("panda_drawing_joints.csv", t, q)
    print(f"drawing: IK tool-point error at most {error * 1e3:.2f} mm")
    t, q, goal = block_stacking()
    write("panda_block_stacking_joints.csv", t, q)
    print(f"block stacking: the goal over the taller stack is {np.round(goal, 4).tolist()}")


if __name__ == "__main__":
    main()
