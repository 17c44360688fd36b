"""Checks of assets/baxter_arm.xml against the URDF numbers in the reference
(../shared/reference/baxter_arm_parameters.md).

The reference kinematics (home matrix M and space screw axes, section D) and the URDF inertials (section B3)
are typed in here; the product of exponentials is evaluated with Rodrigues' formula, independent of MuJoCo.
"""

from pathlib import Path

import mujoco
import numpy as np
import pytest

ARM_XML = Path(__file__).resolve().parents[1] / "assets" / "baxter_arm.xml"

JOINTS = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
BODIES = (
    "upper_shoulder",
    "lower_shoulder",
    "upper_elbow",
    "lower_elbow",
    "upper_forearm",
    "lower_forearm",
    "wrist",
    "hand",
)

# URDF B1 lower / upper
JOINT_RANGES = np.array(
    [
        [-1.70167993878, 1.70167993878],
        [-2.147, 1.047],
        [-3.05417993878, 3.05417993878],
        [-0.05, 2.618],
        [-3.059, 3.059],
        [-1.57079632679, 2.094],
        [-3.059, 3.059],
    ]
)
PEAK_TORQUE = np.array([50.0, 50.0, 50.0, 50.0, 15.0, 15.0, 15.0])  # thesis Table 5.4 / XACRO

# URDF B3: mass, COM, (ixx, ixy, ixz, iyy, iyz, izz) about the COM, link frame
INERTIALS = {
    "upper_shoulder": (
        5.70044,
        (0.01783, 0.00086, 0.19127),
        (0.04709102262, 0.00012787556, 0.00614870039, 0.03766976455, 0.00078086899, 0.03595988478),
    ),
    "lower_shoulder": (
        3.22698,
        (0.06845, 0.00269, -0.00529),
        (0.01175209419, -0.00030096398, 0.00207675762, 0.0278859752, -0.00018821993, 0.02078749298),
    ),
    "upper_elbow": (
        4.31272,
        (-0.00276, 0.00132, 0.18086),
        (0.02661733557, 0.00029270634, 0.00392189887, 0.02844355207, 0.0010838933, 0.01248008322),
    ),
    "lower_elbow": (
        2.07206,
        (0.02611, 0.00159, -0.01117),
        (0.00711582686, 0.00036036173, 0.0007459496, 0.01318227876, -0.00019663418, 0.00926852064),
    ),
    "upper_forearm": (
        2.24665,
        (-0.00168, 0.0046, 0.13952),
        (0.01667742825, 0.00018403705, 0.00018657629, 0.01675457264, -0.00064732352, 0.0037463115),
    ),
    "lower_forearm": (
        1.60979,
        (0.06041, 0.00697, 0.006),
        (0.00387607152, -0.00044384784, -0.00021115038, 0.00700537914, 0.00015348067, 0.0055275524),
    ),
    "wrist": (
        0.35093,
        (0.00198, 0.00125, 0.01855),
        (0.00025289155, 0.00000575311, -0.00000159345, 0.0002688601, -0.00000519818, 0.0003074118),
    ),
    "hand": (
        0.19125,
        (0.01093, 0.00042, -0.01532),
        (0.00017588, 0.00000147073, 0.0000243633, 0.00021166377, 0.00000172689, 0.00023745397),
    ),
}
TOTAL_MASS = 19.71082

# Reference section D: home matrix of left_hand in the arm-mount frame and space screw axes (w; v)
M_HOME = np.array(
    [
        [0.0, 0.0, 1.0, 1.092930],
        [0.0, 1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0, 0.202388],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
SCREWS = np.array(
    [
        [0, 0, 1, 0, -0.055695, 0],
        [0, 1, 0, -0.281388, 0, 0.124695],
        [1, 0, 0, 0, 0.281388, 0],
        [0, 1, 0, -0.212388, 0, 0.489115],
        [1, 0, 0, 0, 0.212388, 0],
        [0, 1, 0, -0.202388, 0, 0.863405],
        [1, 0, 0, 0, 0.202388, 0],
    ],
    dtype=float,
)
T_WORLD_MOUNT = np.eye(4)
T_WORLD_MOUNT[2, 3] = 1.0
EE_OFFSET = 0.05
GRAVITY = np.array([0.0, 0.0, -9.81])


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _exp_twist(screw, theta):
    """Matrix exponential of a unit-rotation twist (Rodrigues; Lynch & Park eq. 3.88)."""
    w, v = screw[:3], screw[3:]
    k = _skew(w)
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * k @ k
    g = np.eye(3) * theta + (1.0 - np.cos(theta)) * k + (theta - np.sin(theta)) * k @ k
    t[:3, 3] = g @ v
    return t


def _poe_world(q):
    t = np.eye(4)
    for screw, qi in zip(SCREWS, q, strict=True):
        t = t @ _exp_twist(screw, qi)
    return T_WORLD_MOUNT @ t @ M_HOME


def _site_pose(data, name):
    t = np.eye(4)
    t[:3, :3] = data.site(name).xmat.reshape(3, 3)
    t[:3, 3] = data.site(name).xpos
    return t


def _quat_to_mat(quat):
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(ARM_XML))


def _random_q(rng, n=None):
    size = 7 if n is None else (n, 7)
    return rng.uniform(JOINT_RANGES[:, 0], JOINT_RANGES[:, 1], size=size)


def test_forward_kinematics_matches_poe(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(_site_pose(data, "ft_site"), T_WORLD_MOUNT @ M_HOME, atol=1e-9, rtol=0)

    t_ee = np.eye(4)
    t_ee[2, 3] = EE_OFFSET
    rng = np.random.default_rng(20261212)
    for q in _random_q(rng, 200):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        t_ref = _poe_world(q)
        t_hand = _site_pose(data, "ft_site")
        np.testing.assert_allclose(t_hand[:3, 3], t_ref[:3, 3], atol=1e-6, rtol=0)
        np.testing.assert_allclose(t_hand[:3, :3], t_ref[:3, :3], atol=1e-6, rtol=0)
        t_tip = _site_pose(data, "ee")
        np.testing.assert_allclose(t_tip, t_ref @ t_ee, atol=1e-6, rtol=0)


def test_mass_com_inertia(model):
    moving = [model.body(name).id for name in BODIES]
    assert set(moving) == set(range(1, model.nbody)) - {model.body("arm_mount").id}
    assert model.body_mass[moving].sum() == pytest.approx(TOTAL_MASS, abs=1e-6)
    assert model.body_mass[model.body("arm_mount").id] == 0.0

    for name, (mass, com, (ixx, ixy, ixz, iyy, iyz, izz)) in INERTIALS.items():
        bid = model.body(name).id
        assert model.body_mass[bid] == pytest.approx(mass, abs=1e-12), name
        np.testing.assert_allclose(model.body_ipos[bid], com, atol=1e-12, rtol=0, err_msg=name)
        r = _quat_to_mat(model.body_iquat[bid])
        inertia = r @ np.diag(model.body_inertia[bid]) @ r.T
        ref = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        np.testing.assert_allclose(inertia, ref, atol=1e-8, rtol=0, err_msg=name)


def test_joints_and_actuators(model):
    assert model.njnt == 7 and model.nu == 7 and model.nv == 7
    for i, name in enumerate(JOINTS):
        jid = model.joint(name).id
        assert jid == i
        assert int(model.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_HINGE)
        assert int(model.jnt_limited[jid]) == 1
        np.testing.assert_allclose(model.jnt_axis[jid], [0.0, 0.0, 1.0], atol=0)
        np.testing.assert_allclose(model.jnt_pos[jid], [0.0, 0.0, 0.0], atol=0)
        np.testing.assert_allclose(model.jnt_range[jid], JOINT_RANGES[i], atol=1e-12, rtol=0)
        dof = model.jnt_dofadr[jid]
        assert model.dof_damping[dof] == pytest.approx(0.7)
        assert model.dof_armature[dof] == pytest.approx(0.01)
        assert model.dof_frictionloss[dof] == 0.0

        aid = model.actuator(name).id
        assert aid == i
        assert int(model.actuator_trntype[aid]) == int(mujoco.mjtTrn.mjTRN_JOINT)
        assert model.actuator_trnid[aid, 0] == jid
        assert model.actuator_gear[aid, 0] == 1.0
        assert int(model.actuator_ctrllimited[aid]) == 1
        np.testing.assert_allclose(model.actuator_ctrlrange[aid], [-PEAK_TORQUE[i], PEAK_TORQUE[i]], atol=0)


def test_only_probe_collides(model):
    probe = model.geom("probe").id
    assert int(model.geom_type[probe]) == int(mujoco.mjtGeom.mjGEOM_CAPSULE)
    assert model.geom_bodyid[probe] == model.body("hand").id
    assert int(model.geom_contype[probe]) == 1 and int(model.geom_conaffinity[probe]) == 1
    assert int(model.geom_condim[probe]) == 3
    np.testing.assert_allclose(model.geom_friction[probe], [0.8, 0.005, 0.0001])
    for g in range(model.ngeom):
        if g != probe:
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0, model.geom(g).name
    # probe from the hand origin to 0.045 along hand z, tip (with the cap) at the ee site
    assert model.geom_size[probe, 0] == pytest.approx(0.005)
    np.testing.assert_allclose(model.geom_pos[probe], [0.0, 0.0, 0.0225], atol=1e-12)
    assert model.geom_size[probe, 1] == pytest.approx(0.0225)
    np.testing.assert_allclose(model.site("ee").pos, [0.0, 0.0, EE_OFFSET], atol=0)
    np.testing.assert_allclose(model.site("ft_site").pos, [0.0, 0.0, 0.0], atol=0)
    np.testing.assert_allclose(model.site("ft_site").quat, [1.0, 0.0, 0.0, 0.0], atol=0)


def _gravity_q(model, rng):
    """A random q whose gravity torques the motors can hold (s1 needs > 50 N m when stretched out)."""
    data = mujoco.MjData(model)
    for _ in range(1000):
        q = _random_q(rng)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        if np.all(np.abs(data.qfrc_bias) < 0.9 * PEAK_TORQUE):
            return q
    raise AssertionError("no holdable configuration found")


def test_gravity_bias_and_wrist_force_sensor(model):
    rng = np.random.default_rng(7)
    data = mujoco.MjData(model)
    for _ in range(5):
        data.qpos[:] = _random_q(rng)
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        # independent: gravity torque = -sum_i J_com_i^T m_i g
        tau_g = np.zeros(model.nv)
        jacp = np.zeros((3, model.nv))
        for name in BODIES:
            bid = model.body(name).id
            mujoco.mj_jacBodyCom(model, data, jacp, None, bid)
            tau_g -= jacp.T @ (model.body_mass[bid] * GRAVITY)
        np.testing.assert_allclose(data.qfrc_bias, tau_g, atol=1e-9, rtol=0)
        rne = np.zeros(model.nv)
        mujoco.mj_rne(model, data, 0, rne)
        np.testing.assert_allclose(data.qfrc_bias, rne, atol=1e-9, rtol=0)

    # hold the arm at rest with gravity compensation through the motors and read the wrist F/T sensor
    mujoco.mj_resetData(model, data)
    data.qpos[:] = _gravity_q(model, rng)
    mujoco.mj_forward(model, data)
    for _ in range(10):
        data.ctrl[:] = data.qfrc_bias
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    assert np.abs(data.qvel).max() < 1e-6

    r_site = data.site("ft_site").xmat.reshape(3, 3)
    f_world = r_site @ data.sensor("ft_force").data
    t_world = r_site @ data.sensor("ft_torque").data
    m_hand = INERTIALS["hand"][0]
    # Sign convention (measured): MuJoCo's force/torque sensors report the wrench that the PARENT body (wrist)
    # exerts on the site's body (hand), expressed in the site frame. At rest that wrench carries the hand's
    # weight, so the reading rotated to world is m_hand * g pointing UP (+z), not the downward weight; the
    # torque is the moment of that supporting force about the site: r_com x (m_hand * g * z_hat).
    # A contact force F_c on the probe therefore changes the force reading by -F_c (in quasi-statics).
    expected_f = np.array([0.0, 0.0, m_hand * 9.81])
    np.testing.assert_allclose(f_world, expected_f, atol=0.01 * m_hand * 9.81, rtol=0)
    r_com = data.xipos[model.body("hand").id] - data.site("ft_site").xpos
    np.testing.assert_allclose(
        t_world, np.cross(r_com, expected_f), atol=0.01 * np.abs(t_world).max(), rtol=0
    )
