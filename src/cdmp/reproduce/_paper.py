"""The paper's experiments as ``cdmp reproduce`` runs them: scenario files and run settings,
defined once for the runs, the figures and the report."""

from __future__ import annotations

SCENARIOS = {
    "cone": "cone.yaml",
    "apf": "apf.yaml",
    "runtime": "wall.yaml",
    "fidelity": "fidelity.yaml",
    "chess": "chess.yaml",
    "draw_rectangle": "draw_rectangle.yaml",
    "draw_triangle": "draw_triangle.yaml",
    "stack": "stack.yaml",
}
"""Experiment name (figure ``<name>.png``, ``experiment`` in the table) -> scenario file."""

SHAPE_METRIC = ("draw_rectangle", "draw_triangle")
"""Experiments whose deviation is the Fréchet distance to the demonstration (the drawn shape)."""

RUNTIME_POINTS = {False: (10, 25, 50, 100, 200, 400), True: (10, 25, 50)}
"""Collocation grids of the runtime experiment, by ``quick``."""
RUNTIME_REPEATS = {False: 3, True: 1}
"""Solves per method in the runtime experiment, by ``quick``; its times are their median."""
FIDELITY_POINTS = (10, 50)
"""Collocation grids of the fidelity experiment: one too coarse to stay out of the ball between its
nodes, one fine enough."""
MAX_DEVIATIONS = {
    False: {"draw_rectangle": (None, 0.04, 0.025, 0.015), "draw_triangle": (None, 0.04, 0.025, 0.015)},
    True: {"draw_rectangle": (None, 0.015), "draw_triangle": (None,)},
}
"""Deviation bounds (m) of the drawings' CDMP families; ``None`` is no bound. With ``--quick`` the
rectangle keeps its tightest (infeasible) bound and the triangle none, whose infeasible solve is
the slowest step of the run."""

PAPER = {
    "cone": "A CDMP stays inside a cone whose radius grows with height, where the demonstrated motion "
    "leaves its narrow part.",
    "apf": "On a straight-line demonstration with adversarially placed obstacles, a DMP with a "
    "potential field is trapped in a local minimum or collides, while the CDMP reaches the goal.",
    "runtime": "The solve time of the collocation transcription grows with the number of collocation "
    f"points n (the wall hop, n = {RUNTIME_POINTS[False][0]} to {RUNTIME_POINTS[False][-1]}).",
    "fidelity": "Too few collocation points let the motion pass through an obstacle between the points "
    f"(n = {FIDELITY_POINTS[0]}); enough points make it safe (n = {FIDELITY_POINTS[1]}).",
    "chess": "A knight move with a new piece on the way: the DMP collides with it, the CDMP does not.",
    "draw_rectangle": "Drawing on a whiteboard with keep-out sets on the strokes: the CDMP avoids them "
    "and keeps the drawn shape; a bound on the deviation limits how far it departs.",
    "draw_triangle": "Drawing on a whiteboard with keep-out sets on the strokes: the CDMP avoids them "
    "and keeps the drawn shape; a bound on the deviation limits how far it departs.",
    "stack": "Pick-and-place onto a stack with a box introduced on the way: the CDMP goes around the "
    "box and places the block.",
}
"""What the paper claims, per experiment; the report tests each claim on the run's rows."""

ROBOT_SCENARIOS = {
    "gen3_wall_hop": "gen3_wall_hop.yaml",
    "gen3_chess_knight": "gen3_chess_knight.yaml",
    "panda_joint_limit": "panda_joint_limit.yaml",
    "panda_self_collision": "panda_self_collision.yaml",
    "panda_drawing": "panda_drawing.yaml",
    "panda_block_stacking": "panda_block_stacking.yaml",
}
"""The robot experiments (issue #10), planned in joint space and replayed on the real meshes in
MuJoCo; run when the ``robots`` extra is installed. Experiment name -> scenario file."""

ROBOT_QUICK = ("panda_block_stacking",)
"""The robot experiments of a ``--quick`` run."""

ROBOTS_EXTRA = "pip install 'cdmp[robots]' (and pip install --no-deps robosuite for the Kinova Gen3)"
"""What to install for the robot experiments."""

ROBOT_TASKS = {
    "gen3_wall_hop": "Gen3 wall hop: a reach taught across a table, a new 0.2 m wall in the way.",
    "gen3_chess_knight": "Gen3 chess knight move: a new 0.2 m piece between the squares.",
    "panda_joint_limit": "Panda reach whose new start and goal swing the nominal elbow past its joint limit.",
    "panda_self_collision": "Panda reach whose new goal folds the nominal arm into itself.",
    "panda_drawing": "Panda whiteboard drawing: the pen kept within 1 cm of the board, a new keep-out on "
    "the stroke.",
    "panda_block_stacking": "Panda block stacking: a taller stack (a goal 5 cm higher) and a new 0.24 m "
    "block in the way; the whole arm, hand and fingers included, clear of the table and the blocks.",
}
"""What each robot experiment asks; the report tests on the run's rows that the plain joint-space
DMP leaves the safe set and that the CDMP is certified and clear on the real meshes."""
