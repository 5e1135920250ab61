"""Robot arms for the joint-space CDMP (needs the optional extra ``cdmp[robots]``).

``load_robot("kinova_gen3" | "panda" | PATH, tool=[x, y, z])`` returns a :class:`Robot`:

- ``name``, ``joint_names`` (the model's joint order), ``lower``, ``upper`` (radians, from the
  model file; +-inf for a joint without limits), ``max_velocity``, ``max_acceleration`` (data sheet,
  or None);
- ``radii`` (m,), ``sphere_link`` (m,), ``link_names``: the sphere cover, which provably contains
  every link's collision geometry (:mod:`cdmp.robots.cover`); ``cover_excess``: by link name, a
  proved bound (m) of how far its cover reaches beyond that geometry;
- ``self_pairs`` (p, 2): sphere pairs of links that may collide (i < j);
- ``centers(ns, q)`` and ``tool_point(ns, q)``: forward kinematics over the namespace
  (:mod:`cdmp.robots.kinematics`), ``ns`` one of ``cdmp.shapes.NUMPY`` / ``CASADI``;
  ``cover_and_tool(q)``: both in numpy from one forward kinematics, coordinates first
  ((3, m, n) and (3, n));
- ``center_speed_bound`` (m,), ``tool_speed_bound``: proved bounds of ``||dp/dq||_2`` over all q;
  ``pair_speed_bound`` (p,): of the Lipschitz constant of each self pair's distance in q;
- ``model_file``: the URDF / MJCF with the real collision meshes (:mod:`cdmp.robots.mujoco_check`).
"""

import os

# before anything imports mujoco, whose renderer reads it once (see render.py)
os.environ.setdefault("MUJOCO_GL", "egl")

from cdmp.robots.robot import Robot, load_robot

__all__ = ["Robot", "load_robot"]
