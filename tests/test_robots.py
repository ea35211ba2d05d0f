"""The robot layer: segments, closest points and Jacobians, built-in robots.

The Puma 560 is checked against the Robotics Toolbox for Python (frames,
frame velocities from its analytic Jacobians, rne, inertia); everything else
against finite differences and brute force.
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np
import pinocchio as pin
import pytest

from dangerfield import robots

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
NAMES = ("puma560", "panda", "ur5")


@pytest.fixture(scope="module")
def loaded():
    return {name: robots.load(name) for name in NAMES}


@pytest.fixture(scope="module")
def rtb_puma():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import roboticstoolbox as rtb

        # nofriction() alone keeps viscous friction; the model has none.
        puma = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=True)
        partial = [rtb.DHRobot(puma.links[:i]) for i in range(1, 7)]
    return puma, partial


def random_states(robot, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.model.lowerPositionLimit, -np.pi)
    hi = np.minimum(robot.model.upperPositionLimit, np.pi)
    for _ in range(n):
        yield rng.uniform(lo, hi), rng.normal(size=robot.nv), rng.normal(size=robot.nv)


def random_points(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.5], size=(n, 3))


# --------------------------------------------------------------------------
# Puma 560 against the Robotics Toolbox


def test_puma560_frames_match_rtb_fkine_all_to_1e12(rtb_puma):
    puma, _ = rtb_puma
    robot = robots.load("puma560")
    model, data = robot.model, robot.data
    for q, _, _ in random_states(robot, 10, 1):
        pin.framesForwardKinematics(model, data, q)
        for i, T in enumerate(puma.fkine_all(q)):
            M = data.oMf[model.getFrameId(f"link{i}")]
            np.testing.assert_allclose(M.homogeneous, T.A, rtol=0, atol=1e-12)


def test_puma560_frame_velocities_match_rtb_jacob0_to_1e12(rtb_puma):
    _, partial = rtb_puma
    robot = robots.load("puma560")
    model, data = robot.model, robot.data
    for q, dq, _ in random_states(robot, 10, 2):
        pin.forwardKinematics(model, data, q, dq)
        pin.updateFramePlacements(model, data)
        for i, sub in enumerate(partial, start=1):
            J = sub.jacob0(q[:i])
            v = pin.getFrameVelocity(model, data, model.getFrameId(f"link{i}"), LWA)
            np.testing.assert_allclose(v.linear, J[:3] @ dq[:i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(v.angular, J[3:] @ dq[:i], rtol=0, atol=1e-12)


def test_puma560_rne_matches_rtb_to_1e9(rtb_puma):
    puma, _ = rtb_puma
    robot = robots.load("puma560")
    model, data = robot.model, robot.data
    np.testing.assert_allclose(model.gravity.linear, puma.gravity, rtol=0, atol=0)
    for q, dq, ddq in random_states(robot, 10, 3):
        tau = pin.rnea(model, data, q, dq, ddq)
        np.testing.assert_allclose(tau, puma.rne(q, dq, ddq), rtol=0, atol=1e-9)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(gravity, puma.rne(q, 0 * dq, 0 * ddq), rtol=0, atol=1e-9)


def test_puma560_inertia_matches_rtb_to_1e9(rtb_puma):
    puma, _ = rtb_puma
    robot = robots.load("puma560")
    model, data = robot.model, robot.data
    for q, _, _ in random_states(robot, 10, 4):
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(M, puma.inertia(q), rtol=0, atol=1e-9)


def test_puma560_armature_is_motor_inertia_times_gear_ratio_squared(rtb_puma):
    puma, _ = rtb_puma
    robot = robots.load("puma560")
    expected = [link.Jm * link.G**2 for link in puma.links]
    np.testing.assert_allclose(robot.model.armature, expected, rtol=1e-15)


def test_puma560_chain_points_are_the_dh_origins(rtb_puma):
    puma, _ = rtb_puma
    robot = robots.load("puma560")
    for q, dq, _ in random_states(robot, 5, 5):
        T = puma.fkine_all(q)
        r_a, _, r_b, _ = robot.segments(q, dq)
        # base(=frame 0 = frame 1's joint), shoulder, frames 2, 3, wrist centre, tool point
        expected = [T[0].t, T[1].t, T[2].t, T[3].t, T[4].t]
        np.testing.assert_allclose(r_a, expected, rtol=0, atol=1e-12)
        tool = T[6].A @ np.array([0.0, 0.0, 0.2, 1.0])
        np.testing.assert_allclose(r_b[-1], tool[:3], rtol=0, atol=1e-12)


def test_puma560_wrist_centre_task_has_no_null_space_motion_of_segments():
    # Tool point at the wrist centre: holding it still moves no segment (the
    # wrist joints only spin segments about themselves)...
    robot = robots.load("puma560", tool_offset=(0.0, 0.0, 0.0))
    assert robot.n_segments == 4
    # ...whereas with the default 0.2 m offset some null-space motion does.
    robot_tool = robots.load("puma560")
    for q, _, _ in random_states(robot, 5, 6):
        for r, moves in ((robot, False), (robot_tool, True)):
            J = r.tool_jacobian(q)
            _, s, vt = np.linalg.svd(J)
            assert s[-1] > 1e-3
            null = vt[3:]  # (3, 6), orthonormal null-space basis
            np.testing.assert_allclose(J @ null.T, 0.0, atol=1e-12)
            speed = max(np.abs(np.concatenate(r.segments(q, n)[1::2])).max() for n in null)
            if moves:
                assert speed > 1e-2
            else:
                assert speed < 1e-12


# --------------------------------------------------------------------------
# every robot: segments, tool point, closest points, Jacobians


@pytest.mark.parametrize("name, n_segments", [("puma560", 5), ("panda", 6), ("ur5", 7)])
def test_segments_shape_and_continuity(loaded, name, n_segments):
    robot = loaded[name]
    assert robot.n_segments == n_segments == len(robot.segment_joints)
    for q, dq, _ in random_states(robot, 5, 7):
        r_a, v_a, r_b, v_b = robot.segments(q, dq)
        for arr in (r_a, v_a, r_b, v_b):
            assert arr.shape == (n_segments, 3) and arr.dtype == np.float64
        assert np.all(np.linalg.norm(r_b - r_a, axis=1) > 1e-3)
        np.testing.assert_array_equal(r_a[1:], r_b[:-1])
        np.testing.assert_array_equal(v_a[1:], v_b[:-1])
        np.testing.assert_array_equal(r_a[0], 0.0)
        np.testing.assert_allclose(r_b[-1], robot.tool_point(q), rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", NAMES)
def test_check_chain_points_accepts_pinocchios_and_nothing_else(loaded, name):
    """The check the controller and the planner make of the Rust kinematics:
    the chain points at q_home to 1e-12 m, else TypeError."""
    robot = loaded[name]
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, np.array(robot.q_home, dtype=float))
    points = robot.chain_positions(data)
    robot.check_chain_points(points)
    moved = points.copy()
    moved[-1, 2] += 1e-9
    with pytest.raises(TypeError, match="chain points could not be reproduced"):
        robot.check_chain_points(moved)


@pytest.mark.parametrize("name", NAMES)
def test_segment_endpoints_are_the_distinct_joint_origins(loaded, name):
    robot = loaded[name]
    model, data = robot.model, robot.data
    chain = list(model.supports[model.frames[robot.tip_frame].parentJoint])
    for q, dq, _ in random_states(robot, 3, 8):
        pin.forwardKinematics(model, data, q)
        origins = [data.oMi[j].translation.copy() for j in chain]
        distinct = [origins[0]]
        for o in origins[1:]:
            if np.linalg.norm(o - distinct[-1]) > 1e-9:
                distinct.append(o)
        pin.updateFramePlacements(model, data)
        tool = data.oMf[robot.tip_frame].act(robot.tool_offset)
        r_a, _, r_b, _ = robot.segments(q, dq)
        np.testing.assert_allclose(np.vstack([r_a, r_b[-1:]]), distinct + [tool], atol=1e-15)


@pytest.mark.parametrize("name", NAMES)
def test_segment_velocities_match_finite_differences_to_1e8(loaded, name):
    robot = loaded[name]
    h = 1e-6
    for q, dq, _ in random_states(robot, 5, 9):
        r_a, v_a, r_b, v_b = robot.segments(q, dq)
        plus = robot.segments(pin.integrate(robot.model, q, h * dq), dq)
        minus = robot.segments(pin.integrate(robot.model, q, -h * dq), dq)
        np.testing.assert_allclose(v_a, (plus[0] - minus[0]) / (2 * h), rtol=0, atol=1e-8)
        np.testing.assert_allclose(v_b, (plus[2] - minus[2]) / (2 * h), rtol=0, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_tool_jacobian_matches_finite_differences_to_1e8(loaded, name):
    robot = loaded[name]
    h = 1e-6
    for q, _, _ in random_states(robot, 3, 10):
        J = robot.tool_jacobian(q)
        assert J.shape == (3, robot.nv)
        for c in range(robot.nv):
            e = np.zeros(robot.nv)
            e[c] = h
            fd = (
                robot.tool_point(pin.integrate(robot.model, q, e))
                - robot.tool_point(pin.integrate(robot.model, q, -e))
            ) / (2 * h)
            np.testing.assert_allclose(J[:, c], fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_q_home_is_not_singular(loaded, name):
    robot = loaded[name]
    model, data = robot.model, robot.data
    assert np.all(robot.q_home >= model.lowerPositionLimit)
    assert np.all(robot.q_home <= model.upperPositionLimit)
    assert np.linalg.svd(robot.tool_jacobian(robot.q_home), compute_uv=False)[-1] > 0.1
    J6 = pin.computeFrameJacobian(model, data, robot.q_home, robot.tip_frame, LWA)
    assert np.linalg.svd(J6, compute_uv=False)[-1] > 0.05


@pytest.mark.parametrize("name", NAMES)
def test_closest_points_match_brute_force_sampling(loaded, name):
    robot = loaded[name]
    q = robot.q_home
    points = random_points(20, 11)
    closest, t, dist = robot.closest_points(q, points)
    L = robot.n_segments
    assert closest.shape == (20, L, 3) and t.shape == (20, L) and dist.shape == (20, L)
    assert np.all((t >= 0) & (t <= 1))
    r_a, _, r_b, _ = robot.segments(q, np.zeros(robot.nv))
    np.testing.assert_allclose(closest, r_a + t[..., None] * (r_b - r_a), rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        dist, np.linalg.norm(points[:, None] - closest, axis=2), rtol=0, atol=1e-15
    )
    s = np.linspace(0.0, 1.0, 20001)
    samples = r_a[None] + s[:, None, None] * (r_b - r_a)[None]  # (S, L, 3)
    brute = np.linalg.norm(points[:, None, None] - samples[None], axis=3)  # (N, S, L)
    best = brute.min(axis=1)
    assert np.all(dist <= best + 1e-15)
    spacing = np.linalg.norm(r_b - r_a, axis=1) / (len(s) - 1)
    assert np.all(best - dist <= spacing**2 + 1e-15)  # a sample lies within spacing/2
    np.testing.assert_allclose(np.abs(t - s[brute.argmin(axis=1)]), 0.0, atol=2 / (len(s) - 1))
    # a single point drops the leading axis
    c1, t1, d1 = robot.closest_points(q, points[3])
    np.testing.assert_array_equal(c1, closest[3])
    np.testing.assert_array_equal(t1, t[3])
    np.testing.assert_array_equal(d1, dist[3])


@pytest.mark.parametrize("name", NAMES)
def test_closest_point_jacobians_match_finite_differences_to_1e6(loaded, name):
    robot = loaded[name]
    model, data = robot.model, robot.data
    h = 1e-6
    points = random_points(4, 12)
    for q, _, _ in random_states(robot, 2, 13):
        J = robot.closest_point_jacobians(q, points)
        assert J.shape == (4, robot.n_segments, 3, robot.nv)
        closest, _, _ = robot.closest_points(q, points)
        pin.forwardKinematics(model, data, q)
        # the material points, in the frame of the body carrying each segment
        local = np.empty_like(closest)
        for k, j in enumerate(robot.segment_joints):
            local[:, k] = [data.oMi[int(j)].actInv(c) for c in closest[:, k]]

        def material(qq, local=local):
            pin.forwardKinematics(model, data, qq)
            out = np.empty_like(local)
            for k, j in enumerate(robot.segment_joints):
                out[:, k] = [data.oMi[int(j)].act(p) for p in local[:, k]]
            return out

        for c in range(robot.nv):
            e = np.zeros(robot.nv)
            e[c] = h
            fd = material(pin.integrate(model, q, e)) - material(pin.integrate(model, q, -e))
            np.testing.assert_allclose(J[..., c], fd / (2 * h), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(robot.closest_point_jacobians(q, points[1]), J[1])


def test_segments_fixed_to_the_base_have_zero_jacobian(loaded):
    robot = loaded["panda"]
    assert robot.segment_joints[0] == 0
    J = robot.closest_point_jacobians(robot.q_home, random_points(3, 14))
    np.testing.assert_array_equal(J[:, 0], 0.0)


def test_workspace_is_not_aliased_by_results(loaded):
    robot = loaded["ur5"]
    q, dq, _ = next(random_states(robot, 1, 15))
    first = [a.copy() for a in robot.segments(q, dq)]
    kept = robot.segments(q, dq)
    robot.segments(robot.q_home, np.ones(robot.nv))
    for a, b in zip(first, kept):
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------
# loading


def test_load_panda_locks_the_fingers():
    robot = robots.load("panda")
    assert (robot.nq, robot.nv, robot.name) == (7, 7, "panda")
    assert robot.tip_frame_name == "panda_hand"
    assert robot.model.frames[robot.tip_frame].name == "panda_hand"
    pin.framesForwardKinematics(robot.model, robot.data, robot.q_home)
    tcp = robot.data.oMf[robot.model.getFrameId("panda_hand_tcp")].translation
    np.testing.assert_allclose(robot.tool_point(robot.q_home), tcp, atol=1e-12)


def test_load_ur5():
    robot = robots.load("UR5")
    assert (robot.nq, robot.nv, robot.name, robot.tip_frame_name) == (6, 6, "ur5", "tool0")
    np.testing.assert_array_equal(robot.tool_offset, 0.0)


def test_load_with_tip_frame_and_offset():
    robot = robots.load("ur5", tip_frame="wrist_3_link", tool_offset=[0.0, 0.0, 0.1])
    pin.framesForwardKinematics(robot.model, robot.data, robot.q_home)
    M = robot.data.oMf[robot.model.getFrameId("wrist_3_link")]
    np.testing.assert_allclose(robot.tool_point(robot.q_home), M.act(np.array([0, 0, 0.1])))


TWO_LINK = """<?xml version="1.0"?>
<robot name="twolink">
  <link name="base"/>
  <link name="upper"><inertial><mass value="1"/><origin xyz="0.25 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="lower"><inertial><mass value="1"/><origin xyz="0.2 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="hand"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="wrist_fixed" type="fixed"><parent link="lower"/><child link="hand"/>
    <origin xyz="0.4 0 0"/></joint>
  {extra}
</robot>
"""

BRANCH = """
  <link name="side"/>
  <joint name="side_joint" type="revolute"><parent link="base"/><child link="side"/>
    <origin xyz="0 0.2 0.1"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
"""

SLIDER = """
  <link name="slide"/>
  <joint name="slider" type="prismatic"><parent link="hand"/><child link="slide"/>
    <origin xyz="0.1 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1" effort="10" velocity="2"/></joint>
"""


def write_urdf(tmp_path, extra="", name="robot.urdf"):
    path = tmp_path / name
    path.write_text(TWO_LINK.replace("{extra}", extra))
    return path


def test_load_urdf_path_default_tip_is_the_last_link(tmp_path):
    path = write_urdf(tmp_path)
    for arg in (path, str(path)):
        robot = robots.load(arg)
        assert (robot.nq, robot.name, robot.tip_frame_name) == (2, "twolink", "hand")
        q = np.array([0.3, -0.7])
        r_a, v_a, r_b, v_b = robot.segments(q, np.array([1.0, 2.0]))
        elbow = [0.5 * np.cos(0.3), 0.5 * np.sin(0.3), 0.3]
        hand = np.add(elbow, [0.4 * np.cos(-0.4), 0.4 * np.sin(-0.4), 0.0])
        np.testing.assert_allclose(r_a, [[0, 0, 0], [0, 0, 0.3], elbow], atol=1e-15)
        np.testing.assert_allclose(r_b[-1], hand, atol=1e-15)
        np.testing.assert_allclose(v_a[:2], 0.0, atol=1e-15)
        # hand velocity: elbow speed 1 rad/s * 0.5 m, hand turns at 3 rad/s
        v_elbow = 1.0 * np.array([-elbow[1], elbow[0], 0.0])
        v_hand = v_elbow + 3.0 * np.array([-(hand[1] - elbow[1]), hand[0] - elbow[0], 0.0])
        np.testing.assert_allclose(v_b[1:], [v_elbow, v_hand], atol=1e-15)


def test_load_urdf_branch_off_the_chain_moves_no_segment(tmp_path):
    robot = robots.load(write_urdf(tmp_path, BRANCH), tip_frame="hand")
    side = robot.model.getJointId("side_joint") - 1  # its velocity index
    assert robot.nv == 3 and robot.n_segments == 3
    q = np.array([0.2, 0.4, -0.5])
    dq = np.zeros(3)
    dq[side] = 5.0
    _, v_a, _, v_b = robot.segments(q, dq)
    np.testing.assert_array_equal(v_a, 0.0)
    np.testing.assert_array_equal(v_b, 0.0)
    np.testing.assert_array_equal(robot.closest_point_jacobians(q, [1, 1, 1])[..., side], 0.0)
    # the tip on the branch: base -> side joint -> side frame (coincident, merged)
    side_robot = robots.load(write_urdf(tmp_path, BRANCH), tip_frame="side")
    assert side_robot.n_segments == 1


def test_robot_from_a_pinocchio_model():
    model = robots.puma560_model()
    robot = robots.Robot(model, "link6", tool_offset=[0, 0, 0.1], name="mine")
    assert robot.model is model and robot.name == "mine" and robot.n_segments == 5
    np.testing.assert_array_equal(robot.q_home, pin.neutral(model))
    assert robot.tip_frame == model.getFrameId("link6")
    assert robots.Robot(model, model.getFrameId("link3")).tip_frame_name == "link3"


# --------------------------------------------------------------------------
# errors


def test_unknown_robot_name_lists_the_known_names():
    with pytest.raises(ValueError, match="unknown robot 'kuka'.*puma560, panda, ur5"):
        robots.load("kuka")


def test_missing_urdf_file_names_the_path(tmp_path):
    path = tmp_path / "nope.urdf"
    with pytest.raises(FileNotFoundError, match="nope.urdf"):
        robots.load(path)
    with pytest.raises(FileNotFoundError, match="nope.urdf"):
        robots.load(str(path))


def test_broken_urdf_names_the_file(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ValueError, match="broken.urdf"):
        robots.load(path)


def test_unknown_tip_frame_lists_the_frames(tmp_path):
    with pytest.raises(ValueError, match="unknown tip frame 'flange'.*panda_link8"):
        robots.load("panda", tip_frame="flange")
    with pytest.raises(ValueError, match="unknown tip frame 'x'.*upper.*hand"):
        robots.load(write_urdf(tmp_path), tip_frame="x")
    with pytest.raises(ValueError, match="out of range.*link6"):
        robots.Robot(robots.puma560_model(), 99)


def test_prismatic_joint_on_the_chain_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="joint 'slider'.*revolute"):
        robots.load(write_urdf(tmp_path, SLIDER), tip_frame="slide")
    assert robots.load(write_urdf(tmp_path, SLIDER), tip_frame="hand").nq == 3


def test_bad_tool_offset():
    with pytest.raises(ValueError, match=r"tool_offset must have shape \(3,\), got \(2,\)"):
        robots.load("puma560", tool_offset=[0.0, 0.1])
    with pytest.raises(ValueError, match="tool_offset must be finite"):
        robots.load("puma560", tool_offset=[0.0, np.nan, 0.1])


def test_argument_shapes_are_checked(loaded):
    robot = loaded["puma560"]
    q, dq, p = robot.q_home, np.zeros(6), np.zeros((2, 3))
    with pytest.raises(ValueError, match=r"^q must have shape \(6,\), got \(5,\)$"):
        robot.segments(q[:5], dq)
    with pytest.raises(ValueError, match=r"^dq must have shape \(6,\), got \(6, 1\)$"):
        robot.segments(q, dq[:, None])
    with pytest.raises(ValueError, match=r"q must be finite, got inf at index \(2,\)"):
        robot.tool_point(np.where(np.arange(6) == 2, np.inf, q))
    with pytest.raises(ValueError, match="q must be an array of real numbers"):
        robot.tool_jacobian(["a"] * 6)
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\) or \(3,\), got \(2, 2"):
        robot.closest_points(q, p[:, :2])
    with pytest.raises(ValueError, match="points must be finite"):
        robot.closest_point_jacobians(q, [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match=r"q must have shape \(6,\), got \(7,\)"):
        robot.closest_point_jacobians(np.zeros(7), p)


# --------------------------------------------------------------------------
# the danger field of a robot


@pytest.mark.parametrize("name", NAMES)
def test_field_methods_are_the_field_of_the_segments(loaded, name):
    import dangerfield

    robot = loaded[name]
    points = random_points(7, 16)
    params = dict(k1=0.5, k2=2.0, gamma=1.5, weighting="length")
    for q, dq, _ in random_states(robot, 2, 17):
        segs = robot.segments(q, dq)
        np.testing.assert_array_equal(
            robot.field(q, dq, points, **params),
            dangerfield.cumulative_field(points, *segs, **params),
        )
        for got, want in zip(
            robot.field_gradient(q, dq, points, **params),
            dangerfield.cumulative_field_gradient(points, *segs, **params),
        ):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(
            robot.danger_vector(q, dq, points, **params),
            dangerfield.danger_vector(points, *segs, **params),
        )
        assert np.shape(robot.field(q, dq, points[0])) == ()
        assert np.shape(robot.danger_vector(q, dq, points[0])) == (3,)


def test_field_methods_defaults_and_errors_follow_the_field_functions(loaded):
    import dangerfield

    robot = loaded["puma560"]
    for method, function in (
        (robot.field, dangerfield.cumulative_field),
        (robot.field_gradient, dangerfield.cumulative_field_gradient),
        (robot.danger_vector, dangerfield.danger_vector),
    ):
        ours = inspect.signature(method).parameters
        theirs = inspect.signature(function).parameters
        for key in ("k1", "k2", "gamma", "weighting"):
            assert ours[key].default == theirs[key].default
        with pytest.raises(ValueError, match="gamma must be >= 1"):
            method(robot.q_home, np.zeros(6), [1.0, 0.0, 0.0], gamma=0.5)
        with pytest.raises(ValueError, match=r"points must have shape"):
            method(robot.q_home, np.zeros(6), [1.0, 0.0])
        with pytest.raises(ValueError, match=r"dq must have shape \(6,\)"):
            method(robot.q_home, np.zeros(5), [1.0, 0.0, 0.0])


@pytest.mark.parametrize("name", ["puma560", "panda", "ur5"])
def test_chain_points_reproduce_segment_points(loaded, name):
    robot = loaded[name]
    chain = robot.chain_points
    assert isinstance(chain, tuple) and len(chain) == robot.n_segments + 1
    assert chain[0][0] == 0
    for j, off in chain:
        assert isinstance(j, int) and 0 <= j < robot.model.njoints
        assert off.shape == (3,) and off.dtype == np.float64 and not off.flags.writeable
    # Only the tool point may be off its joint's origin.
    assert all(not np.any(off) for _, off in chain[:-1])
    data = robot.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = robot.q_home + 0.5 * rng.normal(size=robot.nq)
        pin.forwardKinematics(robot.model, data, q)
        pts = np.array([data.oMi[j].act(off) for j, off in chain])
        assert np.allclose(pts, robot.segment_points(q), atol=1e-15)
        assert np.allclose(pts[-1], robot.tool_point(q), atol=1e-15)
