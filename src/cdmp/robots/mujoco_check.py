"""Independent check of a joint motion in MuJoCo, on the robot's real collision meshes.

Nothing here uses cdmp's sphere cover or SDFs: the robot file is loaded with its collision meshes
(MuJoCo collides their convex hulls), each obstacle becomes a MuJoCo geom (MjSpec), and
``mj_geomDistance`` gives the signed distance of every robot-geom/obstacle pair and of every
self pair of links that may collide (``robot.self_link_pairs``: adjacent, rigidly joined and the
SRDF's disabled links left out). Distances above ``distmax`` are reported as ``distmax``; a pair
is evaluated only at the poses where it may be below the least distance of its kind
(:class:`_Least`), which gives the same minima as every pair at every pose.

Obstacle geoms: sphere, box (a rounded box is checked as its unrounded box, which contains it),
capsule, cylinder, half-space (a MuJoCo plane, solid on the side its normal points away from) and
polytope (the convex hull of its vertices); a ``Moving`` one rides a mocap body placed at its
time. Cones are not supported. A region to stay inside is checked as the solid outside it, for a
half-space and an unrounded box (six half-spaces), not otherwise.
"""

from __future__ import annotations

import itertools

import numpy as np

from cdmp import shapes
from cdmp.robots import model as _model


def _frame_z(normal):
    """Quaternion (w, x, y, z) turning the z axis onto the unit ``normal``."""
    z = np.array([0.0, 0.0, 1.0])
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    axis, c = np.cross(z, n), float(z @ n)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    half = np.arctan2(s, c) / 2
    return np.concatenate([[np.cos(half)], np.sin(half) * axis / s])


def _polytope_vertices(A, b):
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    # a strictly interior point: the centre of the largest inscribed ball (Chebyshev centre)
    norms = np.linalg.norm(A, axis=1)
    res = linprog(
        np.r_[np.zeros(A.shape[1]), -1.0],
        A_ub=np.column_stack([A, norms]),
        b_ub=b,
        bounds=[(None, None)] * A.shape[1] + [(0, None)],
    )
    if res.status != 0 or res.x[-1] <= 0:
        raise ValueError("a polytope obstacle must be bounded with a non-empty interior")
    return HalfspaceIntersection(np.column_stack([A, -b]), res.x[:-1]).intersections


def _add_obstacle(spec, shape, name):
    import mujoco

    G = mujoco.mjtGeom
    moving = isinstance(shape, shapes.Moving)
    base = shape.shape if moving else shape
    body = spec.worldbody.add_body(name=f"{name}_body", mocap=True) if moving else spec.worldbody
    g = body.add_geom(name=name)
    g.rgba = [0.8, 0.3, 0.3, 0.6]
    if base.dim != 3:
        raise ValueError(f"obstacle {name}: the MuJoCo check needs 3-D shapes")
    if isinstance(base, shapes.Sphere):
        g.type, g.size, g.pos = G.mjGEOM_SPHERE, [base.radius, 0, 0], base.center
    elif isinstance(base, shapes.Box):
        g.type, g.size, g.pos = G.mjGEOM_BOX, base.half_extents, base.center
    elif isinstance(base, (shapes.Capsule, shapes.Cylinder)):
        g.type = G.mjGEOM_CAPSULE if isinstance(base, shapes.Capsule) else G.mjGEOM_CYLINDER
        g.size = [base.radius, 0, 0]
        g.fromto = np.concatenate([base.a, base.b])
    elif isinstance(base, shapes.HalfSpace):
        p = base.params()
        g.type, g.size = G.mjGEOM_PLANE, [0, 0, 1]
        g.pos, g.quat = p[:3] * p[3], _frame_z(p[:3])
    elif isinstance(base, shapes.Polytope):
        spec.add_mesh(name=f"{name}_mesh", uservert=_polytope_vertices(base.A, base.b).ravel())
        g.type, g.meshname = G.mjGEOM_MESH, f"{name}_mesh"
    else:
        # a ValueError like every bad scenario input, so the CLI refuses it in one line
        raise ValueError(f"obstacle {name}: a {base.kind} is not supported by the MuJoCo check")  # noqa: TRY004
    return (f"{name}_body", shape.velocity) if moving else None


class Scene:
    """The robot's MuJoCo model with obstacles, and the geom pairs whose distance is checked."""

    def __init__(self, robot, obstacles=(), distmax=0.1):
        import mujoco

        path = robot.model_file
        if path.lower().endswith(".urdf"):
            spec = mujoco.MjSpec.from_string(_model.urdf_for_mujoco(path, robot.fixed_joints))
        else:
            spec = mujoco.MjSpec.from_file(path)
        if "tool" in robot.link_names:
            tool = spec.body(robot.flange).add_geom(name="tool")
            tool.type, tool.size = mujoco.mjtGeom.mjGEOM_CAPSULE, [robot.tool_radius, 0, 0]
            tool.fromto = np.concatenate([np.zeros(3), robot.tool])
        moving = [_add_obstacle(spec, s, f"obstacle{i}") for i, s in enumerate(obstacles)]
        self.model = spec.compile()
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        self.data = mujoco.MjData(self.model)
        self.distmax = float(distmax)
        m = self.model
        self.qpos_index = np.array([m.jnt_qposadr[m.joint(n).id] for n in robot.joint_names])
        self.dof_index = np.array([m.jnt_dofadr[m.joint(n).id] for n in robot.joint_names])
        self.moving = [
            (m.body(b).mocapid[0], np.array(m.body_pos[m.body(b).id]), np.asarray(v))
            for b, v in (x for x in moving if x is not None)
        ]
        link_of = {}
        for g in range(m.ngeom):
            body = m.body(m.geom_bodyid[g]).name
            name = m.geom(g).name
            if name == "tool":
                link_of[g] = "tool"
            elif body in robot.link_names and (m.geom_contype[g] or m.geom_conaffinity[g]):
                link_of[g] = body
        obstacle_geoms = [m.geom(f"obstacle{i}").id for i in range(len(obstacles))]
        allowed = {frozenset((robot.link_names[a], robot.link_names[b])) for a, b in robot.self_link_pairs}
        self.pairs = [(g, o) for g in link_of for o in obstacle_geoms]
        self.pairs += [
            (g, h)
            for g in link_of
            for h in link_of
            if g < h and frozenset((link_of[g], link_of[h])) in allowed
        ]
        self.n_obstacle_pairs = len(obstacle_geoms) * len(link_of)
        # for :meth:`pose` at every sample: MuJoCo makes a new array at every attribute read
        self._qpos, self._kinematics = self.data.qpos, mujoco.mj_kinematics

    def geom_name(self, g):
        """The geom's name, else its body's (URDF collision geoms have none)."""
        m = self.model
        return m.geom(g).name or f"{m.body(m.geom_bodyid[g]).name}[{g}]"

    def pair_name(self, k):
        g, h = self.pairs[k]
        return self.geom_name(g), self.geom_name(h)

    def place(self, t):
        for mocap, pos, velocity in self.moving:
            self.data.mocap_pos[mocap] = pos + velocity * t

    def distances(self, pairs=None):
        """Signed distance of every checked pair (or of the ``pairs`` indices) at the current
        ``data`` state, shape (n_pairs,): the measure that :class:`_Least` takes only where it
        may matter (its tests compare the two)."""
        import mujoco

        m, d = self.model, self.data
        chosen = self.pairs if pairs is None else [self.pairs[k] for k in pairs]
        return np.array([mujoco.mj_geomDistance(m, d, g, h, self.distmax, None) for g, h in chosen])

    def hold(self, q, t_end, least, max_samples=20000):
        """The arm held at ``q`` after ``t_end`` while the moving obstacles go on: its poses are
        added to ``least`` (:class:`_Least`); returns the time the hold lasts until (``t_end``
        without moving obstacles).

        A moving obstacle's centre travels the straight line ``p0 + v t``, so once it is farther
        from the base than the held arm's reach plus its own bounding radius plus ``distmax``, and
        receding, no pair can come within ``distmax`` again: the hold lasts until every moving
        obstacle is there, sampled every millimetre of the fastest one's travel (the resolution of
        a 1 kHz replay of an arm moving at 1 m/s). Only the moving obstacles' pairs change, so
        ``least`` evaluates the others no more.
        """
        m, d = self.model, self.data
        self.pose(q, 0.0)
        arm = sorted({g for g, _ in self.pairs[: self.n_obstacle_pairs]})
        reach = max((np.linalg.norm(d.geom_xpos[g]) + m.geom_rbound[g] for g in arm), default=0.0)
        until, speed = t_end, 0.0
        for mocap, _, v in self.moving:
            body = int(np.flatnonzero(m.body_mocapid == mocap)[0])
            for o in np.flatnonzero(m.geom_bodyid == body):
                vv = float(v @ v)
                if vv == 0.0:
                    continue
                reach_o = reach + m.geom_rbound[o] + self.distmax
                if m.geom_rbound[o] == 0.0:  # a plane has no bounding radius: it never leaves
                    reach_o = np.inf
                p0 = d.geom_xpos[o]  # at t = 0
                t_near = -float(p0 @ v) / vv
                gap = float(np.linalg.norm(p0 + v * t_near))
                if gap < reach_o:
                    until = max(until, t_near + np.sqrt(reach_o**2 - gap**2) / np.sqrt(vv))
                speed = max(speed, np.sqrt(vv))
        if until <= t_end:
            return float(t_end)
        n = (
            int(min(max_samples, np.ceil((until - t_end) * speed / 1e-3)))
            if np.isfinite(until)
            else max_samples
        )
        times = t_end + (np.arange(1, n + 1) / n) * (min(until, t_end + 3600.0) - t_end)
        for tk in times:
            self.pose(q, tk)
            least.add(tk)
        return float(times[-1])

    def pose(self, q, t):
        self._qpos[self.qpos_index] = q
        self.place(t)
        self._kinematics(self.model, self.data)


SLACK = 1e-6
"""Metres by which a pair's bound may exceed the least distance of its kind and the pair still be
evaluated (:class:`_Least`): room for the rounding of MuJoCo's distances, far below any clearance."""
CHUNK = 2048
"""Poses :class:`_Least` keeps before it walks them."""
PROBE = 256
"""Every ``PROBE``-th pose of a chunk has every pair evaluated before the walk (:class:`_Least`),
so that the least distances the walk compares with are near their final values from the start."""
REACH = 10.0
"""Times ``distmax`` up to which :class:`_Least` resolves distances: reported above ``distmax`` as
``distmax``, the pairs farther away would be evaluated again at every pose their geoms move."""


class _Least:
    """The least distance of the obstacle pairs and of the self pairs of a :class:`Scene` over a
    sequence of its poses (:meth:`add`, each after its kinematics), and where each is, evaluating
    a pair only at the poses where it may be below the least of its kind.

    Between two poses every point of a geom moves at most its origin's displacement plus
    ``||R' - R||_F`` (at least the spectral norm of the change of its rotation) times its bounding
    radius (MuJoCo's ``geom_rbound``), and the signed distance of two geoms changes by at most
    what their points move. So, pair by pair, after a pose where it was evaluated, the poses whose
    bound (its value less what its geoms moved since) is at least the least distance of its kind
    found so far are skipped: the least distances, and where they are, equal those of evaluating
    every pair at every pose. (A plane has no bounding radius: a pair with one that turns, which
    no obstacle here does, is evaluated at every pose.) On the Gen3 wall hop's 9 s motion it
    evaluates 1.6 % of its 37 pairs at its 9001 poses (the replay: 0.46 -> 0.20 s).

    Attributes
    ----------
    best : list of 2
        ``(distance, t, pair index)`` of the obstacle pairs and of the self pairs, ``distance``
        ``inf`` for a kind without pairs (final once :meth:`done`).
    """

    def __init__(self, scene):
        import mujoco

        pairs = np.array(scene.pairs, dtype=int).reshape(-1, 2)
        self.scene, self.pairs = scene, pairs
        self.geoms = np.array(sorted(set(pairs.ravel().tolist())), dtype=int)
        column = {g: i for i, g in enumerate(self.geoms.tolist())}
        self.columns = np.array([column[g] for g in pairs.ravel().tolist()], dtype=int).reshape(-1, 2)
        self.kind = (np.arange(len(pairs)) >= scene.n_obstacle_pairs).astype(int)
        self.rbound = np.array(scene.model.geom_rbound, dtype=float)[self.geoms]
        self.best = [(np.inf, np.inf, -1), (np.inf, np.inf, -1)]
        self._bound = np.full(len(pairs), -np.inf)  # of each pair's distance at the last pose walked
        self._last = None  # (X, R) of the last pose walked
        self._data = mujoco.MjData(scene.model)  # the scene's own data is left to its caller
        self._geom_distance = mujoco.mj_geomDistance
        size = len(self.geoms)
        self._t, self._X, self._R = np.empty(CHUNK), np.empty((CHUNK, size, 3)), np.empty((CHUNK, size, 9))
        self._n = 0
        # views of the scene's buffers, made once: MuJoCo makes a new array at every attribute read
        self._xpos, self._xmat = scene.data.geom_xpos, scene.data.geom_xmat

    def add(self, t):
        """The scene's current pose, at time ``t``."""
        k = self._n
        self._t[k] = t
        self._xpos.take(self.geoms, axis=0, out=self._X[k])
        self._xmat.take(self.geoms, axis=0, out=self._R[k])
        self._n += 1
        if self._n == CHUNK:
            self._walk()

    def done(self):
        """Walk the poses added since the last walk; returns :attr:`best`."""
        self._walk()
        return self.best

    def _distance(self, p, j):
        """The distance of pair ``p`` at pose ``j`` of the chunk, counted in :attr:`best`."""
        d, scene = self._data, self.scene
        for g, c in zip(self.pairs[p], self.columns[p]):
            d.geom_xpos[g], d.geom_xmat[g] = self._X[j, c], self._R[j, c]
        value = self._geom_distance(scene.model, d, *self.pairs[p], REACH * scene.distmax, None)
        kind = self.kind[p]
        self.best[kind] = min(self.best[kind], (min(value, scene.distmax), float(self._t[j]), int(p)))
        return value

    def _walk(self):
        """Each pair through the poses kept, evaluated where its bound falls below the least of
        its kind (class docstring); the poses are then dropped, the bounds and the last pose kept."""
        n = self._n
        if n == 0 or not len(self.pairs):
            self._n = 0
            return
        X, R = self._X[:n], self._R[:n]
        X0, R0 = (X[0], R[0]) if self._last is None else self._last
        turn = np.linalg.norm(np.diff(np.concatenate([R0[None], R]), axis=0), axis=2)
        step = np.linalg.norm(np.diff(np.concatenate([X0[None], X]), axis=0), axis=2) + turn * self.rbound
        wild = (self.rbound == 0) & (turn > 0).any(axis=0)
        step[:, wild] = 0.0
        moved = np.cumsum(step, axis=0)  # (n, geoms): since the last pose walked
        low = np.full(len(self.pairs), np.inf)
        for j in range(0, n, PROBE):
            low = np.minimum(low, [self._distance(p, j) for p in range(len(self.pairs))])
        for p in np.argsort(low, kind="stable"):
            a, b = self.columns[p]
            every = bool(wild[a] or wild[b])
            C = moved[:, a] + moved[:, b]
            bound = self._bound[p]  # its bound at pose j is bound - C[j]
            j = 0 if every else int(np.searchsorted(C, bound - self.best[self.kind[p]][0] - SLACK, "right"))
            while j < n:
                bound = self._distance(p, j) + C[j]
                nxt = np.searchsorted(C, bound - self.best[self.kind[p]][0] - SLACK, "right")
                j = j + 1 if every else max(j + 1, int(nxt))
            self._bound[p] = bound - C[-1]
        self._last = X[-1].copy(), R[-1].copy()
        self._n = 0


def resample(t, q, rate=1000.0):
    """The motion at ``rate`` Hz or finer (its own samples kept): ``t_fine`` (N,), ``q_fine`` (N, d),
    a cubic spline through the samples where they are coarser."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    if len(t) < 2 or np.max(np.diff(t)) <= 1.0 / rate + 1e-12:
        return t, q
    from scipy.interpolate import CubicSpline  # imported when needed: 0.7 s in a new process

    fine = np.union1d(np.arange(t[0], t[-1], 1.0 / rate), t)
    return fine, CubicSpline(t, q, axis=0)(fine)


def _summary(scene, least):
    """The minimum distance of ``least`` (:class:`_Least`), of each kind and where it is; a kind
    without pairs counts as ``distmax``."""
    best = least.done()
    obstacle, own = (float(v) if np.isfinite(v) else float(scene.distmax) for v, _, _ in best)
    where = None
    if np.isfinite(min(best)[0]):
        _, t, k = min(best)
        where = {"t": t, "geoms": list(scene.pair_name(k))}
    return {
        "min_distance": min(obstacle, own),
        "where": where,
        "min_obstacle_distance": obstacle,
        "min_self_distance": own,
    }


def check_motion(robot, t, q, obstacles=(), rate=1000.0, distmax=0.1):
    """Replay ``q(t)`` at ``rate`` Hz or finer and measure distances on the real meshes.

    Parameters
    ----------
    robot : Robot
    t : array, shape (n,)
    q : array, shape (n, n_joints), the robot's joint order
    obstacles : list of cdmp shapes (3-D), in the base frame; ``Moving`` ones at their time

    Returns
    -------
    dict
        ``min_distance`` (m; every checked pair, capped at ``distmax``), ``where`` (t, geom
        names), ``min_obstacle_distance``, ``min_self_distance``, ``joint_limit_violation`` (rad,
        0 if none) and ``joint_limit_where`` (t, joint), ``penetrates``, ``ok``, ``rate_hz``,
        ``n_samples``, ``n_pairs``, and ``held_until`` (s): with moving obstacles the arm is then
        held at its last pose until none of them can come within ``distmax`` of it
        (:meth:`Scene.hold`), since a robot that runs the motion stays there.
    """
    scene = Scene(robot, obstacles, distmax)
    tf, qf = resample(t, q, rate)
    least = _Least(scene)
    for n in range(len(tf)):
        scene.pose(qf[n], tf[n])
        least.add(tf[n])
    over = np.maximum(qf - robot.upper, robot.lower - qf)
    n, j = np.unravel_index(np.argmax(over), over.shape)
    held_until = scene.hold(qf[-1], tf[-1], least)
    out = _summary(scene, least)
    violation = max(0.0, float(over[n, j]))
    out.update(
        joint_limit_violation=violation,
        joint_limit_where={"t": float(tf[n]), "joint": robot.joint_names[j]} if violation else None,
        penetrates=out["min_distance"] < 0,
        ok=out["min_distance"] >= 0 and violation == 0,
        rate_hz=float(1.0 / np.max(np.diff(tf))) if len(tf) > 1 else float("inf"),
        n_samples=len(tf),
        held_until=held_until,
        n_pairs=len(scene.pairs),
        distmax=scene.distmax,
    )
    return out


def execute_motion(robot, t, q, qd, qdd, obstacles=(), kp=400.0, kd=40.0, dt=1e-3, distmax=0.1):
    """Execute the motion in MuJoCo's dynamics under a computed-torque joint controller.

    At every step of ``dt`` (1 kHz) the controller asks for the acceleration
    ``qdd_ref + kp (q_ref - q) + kd (qd_ref - qd)`` and MuJoCo's inverse dynamics
    (``mj_inverse``: inertia, Coriolis, gravity and joint damping of the model) turn it into the
    joint torques applied; contacts are off, so the distances measure what the executed arm would
    have hit. References between samples are cubic splines of ``q`` (``qd``, ``qdd`` interpolated
    linearly).

    Parameters
    ----------
    t : array (n,); q, qd, qdd : arrays (n, n_joints)

    Returns
    -------
    dict
        ``tracking_error_max`` and ``tracking_error_rms`` (rad, over joints and time),
        ``min_distance`` (m) and ``where`` of the executed motion, ``t`` (N,), ``q`` (N, n_joints).
    """
    import mujoco

    scene = Scene(robot, obstacles, distmax)
    m, d = scene.model, scene.data
    m.opt.timestep = dt
    t = np.asarray(t, float)
    steps = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    if len(steps) == len(t) and np.allclose(steps, t, rtol=0.0, atol=1e-12):
        q_ref = np.asarray(q, float)  # already at the control rate (check_plan's samples)
    else:
        from scipy.interpolate import CubicSpline  # imported when needed: 0.7 s in a new process

        q_ref = CubicSpline(t, q, axis=0)(steps)
    qd_ref = np.column_stack([np.interp(steps, t, c) for c in np.asarray(qd, float).T])
    qdd_ref = np.column_stack([np.interp(steps, t, c) for c in np.asarray(qdd, float).T])
    iq, iv = scene.qpos_index, scene.dof_index
    d.qpos[iq], d.qvel[iv] = q_ref[0], qd_ref[0]
    executed = np.empty_like(q_ref)
    least = _Least(scene)
    # views of the data's buffers, made once (MuJoCo makes a new array at every attribute read);
    # nothing but this writes ctrl
    qpos, qvel, qacc, applied, inverse = d.qpos, d.qvel, d.qacc, d.qfrc_applied, d.qfrc_inverse
    d.ctrl[:] = 0.0
    for n, tn in enumerate(steps):
        scene.place(tn)
        mujoco.mj_kinematics(m, d)  # for the distances: mj_inverse and mj_step compute the rest
        q_now = qpos[iq]
        executed[n] = q_now
        least.add(tn)
        qacc[:] = 0.0
        qacc[iv] = qdd_ref[n] + kp * (q_ref[n] - q_now) + kd * (qd_ref[n] - qvel[iv])
        mujoco.mj_inverse(m, d)
        applied[:] = inverse
        mujoco.mj_step(m, d)
    err = executed - q_ref
    out = _summary(scene, least)
    out.update(
        tracking_error_max=float(np.abs(err).max()),
        tracking_error_rms=float(np.sqrt(np.mean(err**2))),
        t=steps,
        q=executed,
    )
    return out


_CHECKED_SHAPES = (
    shapes.Sphere,
    shapes.Box,
    shapes.Capsule,
    shapes.Cylinder,
    shapes.HalfSpace,
    shapes.Polytope,
)


def world_obstacles(world):
    """The obstacles of a joint safe set's world, as the MuJoCo check can take them.

    Parameters
    ----------
    world : SafeSet or None
        In the base frame.

    Returns
    -------
    obstacles : list of shapes
        Every avoided shape it supports, and a half-space or unrounded box to stay inside as its
        complement (the solid the arm must not enter): a box's is the union of the six
        half-spaces beyond its faces.
    unchecked : list of str
        The shapes it cannot take (cones, and any other region to stay inside), by ``kind``.
    """
    obstacles, unchecked = [], []
    for shape in [] if world is None else world.avoid:
        base = shape.shape if isinstance(shape, shapes.Moving) else shape
        if isinstance(base, _CHECKED_SHAPES):
            obstacles.append(shape)
        else:
            unchecked.append(f"avoid {shape.kind}")
    for shape in [] if world is None else world.stay_inside:
        if isinstance(shape, shapes.HalfSpace):
            obstacles.append(shapes.HalfSpace(-shape.normal, -shape.offset))
        elif isinstance(shape, shapes.Box) and shape.rounding == 0.0 and shape.dim == 3:
            for axis, side in itertools.product(range(3), (1.0, -1.0)):
                normal = np.zeros(3)
                normal[axis] = side  # beyond the face x_axis = c + side h: side x_axis >= side c + h
                obstacles.append(
                    shapes.HalfSpace(-normal, -(side * shape.center[axis] + shape.half_extents[axis]))
                )
        else:
            unchecked.append(f"stay inside {shape.kind}")
    return obstacles, unchecked


def check_plan(robot, world, t, q, qd, qdd):
    """The MuJoCo check of a planned motion: its replay on the real meshes and its execution.

    Parameters
    ----------
    robot : Robot
    world : SafeSet or None
        The joint safe set's world, in the base frame (see :func:`world_obstacles`).
    t : array, shape (n,)
        At 1 kHz or finer, so that nothing is interpolated.
    q, qd, qdd : arrays, shape (n, n_joints)

    Returns
    -------
    dict
        ``ran`` (True), ``ok`` (the replay and the execution clear every mesh, the replay inside
        the joint limits), ``min_distance``, ``where``, ``min_obstacle_distance``,
        ``min_self_distance``, ``joint_limit_violation``, ``joint_limit_where``, ``rate_hz``,
        ``n_pairs``, ``distmax`` of the replay; ``executed`` with ``min_distance``, ``where``,
        ``tracking_error_max`` and ``tracking_error_rms`` (rad); ``unchecked``, the world's
        shapes it could not take.
    """
    obstacles, unchecked = world_obstacles(world)
    replay = check_motion(robot, t, q, obstacles)
    run = execute_motion(robot, t, q, qd, qdd, obstacles)
    executed = {k: run[k] for k in ("min_distance", "where", "tracking_error_max", "tracking_error_rms")}
    keep = (
        "min_distance",
        "where",
        "min_obstacle_distance",
        "min_self_distance",
        "joint_limit_violation",
        "joint_limit_where",
        "rate_hz",
        "held_until",
        "n_pairs",
        "distmax",
    )
    return {
        "ran": True,
        "ok": bool(replay["ok"] and executed["min_distance"] >= 0),
        **{k: replay[k] for k in keep},
        "executed": executed,
        "unchecked": unchecked,
    }
