"""Forward kinematics of the robot chains: equal to MuJoCo's, numpy = CasADi, the Gen3 equal to
its published DH table, and the proved speed bounds never exceeded."""

import casadi as ca
import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("trimesh")

import mujoco

from cdmp import SafeSet
from cdmp.joint_safe_set import JointSafeSet
from cdmp.robots import load_robot
from cdmp.robots.model import BUILTIN, chain_from_model, compile_model
from cdmp.shapes import CASADI, NUMPY, Box

MODELS = ["kinova_gen3", "panda"]


def random_q(lower, upper, n, seed=0):
    lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, len(lo)))


@pytest.fixture(scope="module", params=MODELS)
def robot(request):
    return load_robot(request.param, tool=[0.0, 0.0, 0.1])


def assert_frames_equal_mujoco(m):
    """cdmp's link frames of compiled model ``m`` equal ``mj_kinematics``'s to 1e-9 on 20 random
    poses inside its limits."""
    chain, _, limits = chain_from_model(m)
    Q = random_q(limits[:, 0], limits[:, 1], 20)
    frames = chain.frames(NUMPY, Q)
    d = mujoco.MjData(m)
    for n, q in enumerate(Q):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for k, (R, p) in enumerate(frames):
            pos = np.array([np.broadcast_to(v, (len(Q),))[n] for v in p])
            rot = np.array([[np.broadcast_to(v, (len(Q),))[n] for v in row] for row in R])
            assert np.max(np.abs(pos - d.xpos[k + 1])) < 1e-9
            assert np.max(np.abs(rot - d.xmat[k + 1].reshape(3, 3))) < 1e-9


@pytest.mark.parametrize("name", MODELS)
def test_link_frames_equal_mujoco_kinematics_on_random_poses(name):
    assert_frames_equal_mujoco(compile_model(BUILTIN[name]["file"](), BUILTIN[name]["fixed_joints"])[0])


REF_MJCF = """<mujoco model="ref">
  <worldbody>
    <body name="base" euler="0 0 20"><geom type="box" size="0.05 0.05 0.05"/>
      <body name="upper" pos="0 0.02 0.1" quat="0.9 0.1 0.3 0">
        <joint name="shoulder" axis="0.2 1 0" pos="0 0 0.03" range="-80 80" ref="40"/>
        <geom type="box" size="0.025 0.025 0.2" pos="0 0 0.2"/>
        <body name="lower" pos="0 0 0.4"><joint name="elbow" axis="1 0 0" range="-100 100" ref="-25"/>
          <geom type="box" size="0.02 0.02 0.15" pos="0 0 0.15"/>
          <body name="hand" pos="0.01 0 0.3"><joint name="wrist" axis="0 0 1"/>
            <geom type="box" size="0.02 0.03 0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
"""Hinges with a reference angle (``ref``, in degrees as MJCF's default): MuJoCo turns a body by
``qpos - ref`` from the pose the file gives it."""


def test_link_frames_of_hinges_with_a_reference_angle_equal_mujoco_kinematics(tmp_path):
    path = tmp_path / "ref.xml"
    path.write_text(REF_MJCF)
    m, _ = compile_model(path, ())
    assert m.qpos0[:2] == pytest.approx(np.radians([40, -25]))
    assert_frames_equal_mujoco(m)


def test_numpy_and_casadi_fk_agree_and_casadi_jacobian_matches_finite_differences(robot):
    q = ca.SX.sym("q", robot.n_joints)
    centers = robot.centers(CASADI, q)
    f = ca.Function("f", [q], [ca.vec(centers), ca.jacobian(ca.vec(centers), q)])
    Q = random_q(robot.lower, robot.upper, 5, seed=1)
    batch = robot.centers(NUMPY, Q)
    for n, qn in enumerate(Q):
        value, jac = f(qn)
        assert np.allclose(np.array(value).reshape(3, -1).T, batch[n], atol=1e-12)
        h = 1e-6
        fd = np.column_stack(
            [
                (robot.centers(NUMPY, qn + h * e)[0] - robot.centers(NUMPY, qn - h * e)[0]).T.ravel()
                / (2 * h)
                for e in np.eye(robot.n_joints)
            ]
        )
        assert np.allclose(np.array(jac), fd, atol=1e-6)


def test_tool_point_is_the_tool_offset_in_the_flange_frame(robot):
    Q = random_q(robot.lower, robot.upper, 4, seed=2)
    R, p = robot.link_frames(Q)
    k = robot.flange_index
    expected = p[:, k] + np.einsum("nij,j->ni", R[:, k], robot.tool)
    assert np.allclose(robot.tool_point(NUMPY, Q), expected, atol=1e-12)
    sym = robot.tool_point(CASADI, ca.SX.sym("q", robot.n_joints))
    assert sym.shape == (3, 1)


def test_cover_and_tool_give_the_centres_and_the_tool_point_to_the_bit(robot):
    Q = random_q(robot.lower, robot.upper, 5, seed=3)
    C, tool = robot.cover_and_tool(Q)
    assert np.array_equal(C, robot.centers(NUMPY, Q).transpose(2, 1, 0))
    assert np.array_equal(tool, robot.tool_point(NUMPY, Q).T)


def test_no_self_pairs_distance_changes_faster_than_its_pair_speed_bound(robot):
    """Finite differences along every joint give the gradient of each pair's distance; its norm
    stays below the bound, which counts only the joints between the two links."""
    Q, h = random_q(robot.lower, robot.upper, 40, seed=4), 1e-6
    i, j = robot.self_pairs.T

    def distances(Q):
        C = robot.centers(NUMPY, Q)
        return np.linalg.norm(C[:, i] - C[:, j], axis=2)

    gradient = np.stack(
        [(distances(Q + h * e) - distances(Q - h * e)) / (2 * h) for e in np.eye(robot.n_joints)]
    )
    slope = np.linalg.norm(gradient, axis=0)  # (poses, pairs)
    assert np.all(slope <= robot.pair_speed_bound + 1e-6)
    L = robot.center_speed_bound
    assert np.all(robot.pair_speed_bound <= L[i] + L[j] + 1e-12)
    assert np.median(robot.pair_speed_bound / (L[i] + L[j])) < 0.8
    assert (slope.max(axis=0) / robot.pair_speed_bound).max() > 0.5  # not vacuous: reached within 2x


def test_no_whole_arm_h_changes_faster_than_its_lipschitz_constant_which_is_tighter_than_the_spheres(robot):
    """Finite differences of h (self pairs, a table under the arm, the joint limits; no blend, so
    the smallest term binds) on random pose pairs: the proved constant, which takes the pairs'
    ``pair_speed_bound``, holds, and it is smaller than the one from the spheres' speeds."""
    table = SafeSet(avoid=[Box([0.0, 0.0, -0.05], [2.0, 2.0, 0.04])])
    safe = JointSafeSet(robot, world=table, self_collision=True)
    Q = random_q(robot.lower, robot.upper, 200, seed=6)
    u = np.random.default_rng(7).normal(size=Q.shape)
    step = 1e-4 * u / np.linalg.norm(u, axis=1)[:, None]
    slope = np.abs(safe.h(Q + step) - safe.h(Q)) / 1e-4
    assert np.all(slope <= safe.lipschitz + 1e-6)
    assert safe.lipschitz < 0.8 * safe.sphere_lipschitz
    # not vacuous: along each pose's steepest direction h is within 3x of the bound somewhere
    e, g = 1e-6 * np.eye(robot.n_joints), []
    for k in range(robot.n_joints):
        g.append((safe.h(Q + e[k]) - safe.h(Q - e[k])) / 2e-6)
    steepest = np.linalg.norm(np.array(g), axis=0)
    assert np.all(steepest <= safe.lipschitz + 1e-6)
    assert steepest.max() > safe.lipschitz / 3


def test_center_speed_bound_is_never_exceeded_by_the_jacobian_on_random_q(robot):
    # the bound holds for all q, not only within the joint limits
    Q = np.random.default_rng(3).uniform(-np.pi, np.pi, size=(400, robot.n_joints))
    h = 1e-6
    jac = np.stack(
        [
            (robot.centers(NUMPY, Q + h * e) - robot.centers(NUMPY, Q - h * e)) / (2 * h)
            for e in np.eye(robot.n_joints)
        ],
        axis=-1,
    )  # (n, m, 3, n_joints)
    # ||J||_2 <= ||J||_F, and the proof bounds the Frobenius norm
    frobenius = np.linalg.norm(jac, axis=(2, 3))  # (n, m)
    assert np.all(frobenius <= robot.center_speed_bound[None, :] + 1e-6)
    tool = np.stack(
        [
            (robot.tool_point(NUMPY, Q + h * e) - robot.tool_point(NUMPY, Q - h * e)) / (2 * h)
            for e in np.eye(robot.n_joints)
        ],
        axis=-1,
    )
    assert np.all(np.linalg.norm(tool, axis=(1, 2)) <= robot.tool_speed_bound + 1e-6)
    # and the bound is not vacuous: at most 2.5 times the largest norm seen, plus 0.1 m/rad
    assert np.all(robot.center_speed_bound <= 2.5 * frobenius.max(axis=0) + 0.1)


def gen3_dh_flange(q):
    """Flange position of the Gen3 7-DoF from the classic DH table of the KINOVA Gen3 Ultra
    lightweight robot User Guide (UG-014, "Classic DH parameters" of the 7 DoF robot;
    https://www.kinovarobotics.com/sites/default/files/UG-014_KINOVA_Gen3_Ultra_lightweight_robot_User_guide_EN_R06_0.pdf),
    lengths in m, rounded there to 0.1 mm: alpha, a, d, theta for the base and frames 1..7."""
    table = [
        (np.pi, 0.0, 0.0, 0.0),
        (np.pi / 2, 0.0, -(0.1564 + 0.1284), q[0]),
        (np.pi / 2, 0.0, -(0.0054 + 0.0064), q[1] + np.pi),
        (np.pi / 2, 0.0, -(0.2104 + 0.2104), q[2] + np.pi),
        (np.pi / 2, 0.0, -(0.0064 + 0.0064), q[3] + np.pi),
        (np.pi / 2, 0.0, -(0.2084 + 0.1059), q[4] + np.pi),
        (np.pi / 2, 0.0, 0.0, q[5] + np.pi),
        (np.pi, 0.0, -(0.1059 + 0.0615), q[6] + np.pi),
    ]
    T = np.eye(4)
    for alpha, a, d, theta in table:
        ct, st, ca_, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array(
            [
                [ct, -st * ca_, st * sa, a * ct],
                [st, ct * ca_, -ct * sa, a * st],
                [0, sa, ca_, d],
                [0, 0, 0, 1],
            ]
        )
    return T[:3, 3]


def test_gen3_flange_agrees_with_the_published_dh_table_to_half_a_millimetre():
    robot = load_robot("kinova_gen3")
    Q = random_q(robot.lower, robot.upper, 50, seed=4)
    flange = robot.tool_point(NUMPY, Q)
    dh = np.array([gen3_dh_flange(q) for q in Q])
    assert np.max(np.linalg.norm(flange - dh, axis=1)) < 5e-4


def test_links_of_two_trees_have_the_base_as_their_common_ancestor_and_its_speed_bound():
    from cdmp.robots.kinematics import Chain, local_coefficients

    # two one-joint arms on the base (links 0 and 1), a fixed link on the second (2)
    turn = local_coefficients(np.eye(3), [0.0, 0.0, 0.1], axis=[0, 0, 1], point=[0, 0, 0])
    fixed = local_coefficients(np.eye(3), [0.2, 0.0, 0.0])
    chain = Chain(
        names=["a", "b", "b_tip"],
        parent=np.array([-1, -1, 1]),
        joint=np.array([0, 1, -1]),
        local=np.stack([turn, turn, fixed]),
        joint_axis=np.array([[0.0, 0.0, 1.0]] * 2),
        joint_point=np.zeros((2, 3)),
    )
    assert chain.common_ancestor(2, 1) == 1
    assert chain.common_ancestor(0, 2) == -1
    bound = chain.speed_bound([2], [[0.0, 0.0, 0.0]], above=[chain.common_ancestor(0, 2)])
    assert bound == pytest.approx(chain.speed_bound([2], [[0.0, 0.0, 0.0]]))  # the whole walk: 0.2
    assert bound == pytest.approx([0.2])


def random_chain_mjcf(rng, n):
    """An MJCF chain of ``n`` hinges with random body poses, tilted axes through offset points,
    reference angles on about half of them, and a one-joint branch on the third body."""

    def body(i):
        if i == n:
            return ""
        pos = " ".join(f"{v:.4f}" for v in rng.uniform(-0.15, 0.15, 3) + [0, 0, 0.15])
        quat = " ".join(f"{v:.4f}" for v in rng.normal(size=4))
        axis = " ".join(f"{v:.3f}" for v in rng.normal(size=3))
        point = " ".join(f"{v:.3f}" for v in rng.uniform(-0.05, 0.05, 3))
        ref = rng.uniform(-1, 1) if rng.random() < 0.5 else 0.0
        branch = (
            '<body name="branch" pos="0.05 0 0.1"><joint name="branch" axis="1 0 0" range="-1 1"/>'
            '<geom type="box" size="0.01 0.01 0.01"/></body>'
            if i == 2
            else ""
        )
        return (
            f'<body name="b{i}" pos="{pos}" quat="{quat}"><joint name="j{i}" axis="{axis}" pos="{point}" '
            f'range="-2 2" ref="{ref:.4f}"/><geom type="box" size="0.02 0.02 0.05"/>{branch}{body(i + 1)}</body>'
        )

    return f'<mujoco><compiler angle="radian"/><worldbody>{body(0)}</worldbody></mujoco>'


def test_random_chains_frames_equal_mujoco_and_their_speed_bounds_hold_on_random_poses():
    """On 20 random chains (refs, tilted and offset axes, a branch): the frames equal
    ``mj_kinematics``'s, and no point fixed in a link moves faster than its ``speed_bound``
    (MuJoCo's own Jacobian, ``mj_jac``, at random poses)."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        m = mujoco.MjModel.from_xml_string(random_chain_mjcf(rng, int(rng.integers(3, 8))))
        assert_frames_equal_mujoco(m)
        chain, _, _ = chain_from_model(m)
        links = np.arange(len(chain.names))
        points = rng.uniform(-0.1, 0.1, (len(links), 3))
        bound = chain.speed_bound(links, points)
        d = mujoco.MjData(m)
        for q in rng.uniform(-2, 2, (10, m.nq)):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            for k in links:
                jac = np.zeros((3, m.nv))
                mujoco.mj_jac(m, d, jac, None, d.xpos[k + 1] + d.xmat[k + 1].reshape(3, 3) @ points[k], k + 1)
                assert np.linalg.norm(jac, 2) <= bound[k] * (1 + 1e-12) + 1e-15
