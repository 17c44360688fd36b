"""What the controller is allowed to know: the measured joint state and the wrist F/T wrench.

* Joint sensing: with ``joint_noise_std > 0`` the measured q and qd carry i.i.d. Gaussian noise and
  the controller's B, C + G, J, Jdot and pose are computed from them on a second ``MjData``
  (thesis Algorithm 2, step 5). With zero noise the controller reads the simulation's own MjData.
* Wrench sensing: MuJoCo's ``force``/``torque`` sensors on ``ft_site`` give the interaction wrench
  between the hand and the wrist (the force the wrist exerts on the hand, in the site frame; verified
  in ``tests/test_sensing.py``). A real wrist F/T sensor also sees the hand's own weight and inertia,
  so we remove them with the hand's inertial parameters (a calibrated payload) and its acceleration,
  leaving the environment's wrench on the hand. The controller uses the opposite, ``h_e``: the
  wrench the hand exerts on the environment, referred to the controlled point ``ee``, world frame.
  ``ft_noise_std`` adds i.i.d. Gaussian noise to all six components (N and N m).
* The sensor is sampled at the end of each physics step (where MuJoCo computes acceleration-stage
  sensors) and used by the next step's control: a one-sample (1 ms) delay, as on a real robot.
"""

from __future__ import annotations

import mujoco
import numpy as np

from impedance_gym.jit import HAVE_NUMBA, njit
from impedance_gym.robot import ArmIndices, DataViews


@njit(cache=True)
def _wrench_kernel(force, torque, ft_mat, ft_pos, ee_pos, com, ximat, inertia_diag, origin, cvel, cacc, mass, out):
    """Compiled twin of ``WristForceTorqueSensor.measure_numpy`` (same formulas, loops instead of numpy)."""
    f_int = np.empty(3)
    t_int = np.empty(3)
    for i in range(3):
        f_int[i] = ft_mat[3 * i] * force[0] + ft_mat[3 * i + 1] * force[1] + ft_mat[3 * i + 2] * force[2]
        t_int[i] = ft_mat[3 * i] * torque[0] + ft_mat[3 * i + 1] * torque[1] + ft_mat[3 * i + 2] * torque[2]
    lx, ly, lz = com[0] - origin[0], com[1] - origin[1], com[2] - origin[2]
    wx, wy, wz = cvel[0], cvel[1], cvel[2]
    vx = cvel[3] + wy * lz - wz * ly
    vy = cvel[4] + wz * lx - wx * lz
    vz = cvel[5] + wx * ly - wy * lx
    ax, ay, az = cacc[0], cacc[1], cacc[2]
    acc = np.empty(3)
    acc[0] = cacc[3] + ay * lz - az * ly + wy * vz - wz * vy
    acc[1] = cacc[4] + az * lx - ax * lz + wz * vx - wx * vz
    acc[2] = cacc[5] + ax * ly - ay * lx + wx * vy - wy * vx
    # world inertia I = R diag(i) R^T applied to alpha and omega
    ia = np.empty(3)
    iw = np.empty(3)
    for i in range(3):
        sa = 0.0
        sw = 0.0
        for j in range(3):
            rij = 0.0
            for k in range(3):
                rij += ximat[3 * i + k] * inertia_diag[k] * ximat[3 * j + k]
            sa += rij * cacc[j]
            sw += rij * cvel[j]
        ia[i] = sa
        iw[i] = sw
    f_ext = np.empty(3)
    for i in range(3):
        f_ext[i] = mass * acc[i] - f_int[i]
    # moment of the wrist force about the COM: (ft_pos - com) x f_int
    px, py, pz = ft_pos[0] - com[0], ft_pos[1] - com[1], ft_pos[2] - com[2]
    t_c0 = t_int[0] + py * f_int[2] - pz * f_int[1]
    t_c1 = t_int[1] + pz * f_int[0] - px * f_int[2]
    t_c2 = t_int[2] + px * f_int[1] - py * f_int[0]
    t0 = ia[0] + wy * iw[2] - wz * iw[1] - t_c0
    t1 = ia[1] + wz * iw[0] - wx * iw[2] - t_c1
    t2 = ia[2] + wx * iw[1] - wy * iw[0] - t_c2
    # refer to the ee point: t_ee = t_com + (com - ee) x f_ext, then negate (hand on environment)
    qx, qy, qz = com[0] - ee_pos[0], com[1] - ee_pos[1], com[2] - ee_pos[2]
    out[0] = -f_ext[0]
    out[1] = -f_ext[1]
    out[2] = -f_ext[2]
    out[3] = -(t0 + qy * f_ext[2] - qz * f_ext[1])
    out[4] = -(t1 + qz * f_ext[0] - qx * f_ext[2])
    out[5] = -(t2 + qx * f_ext[1] - qy * f_ext[0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (np.cross costs ~10 us per call; this ~1 us)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class WristForceTorqueSensor(DataViews):
    """Compensated wrist F/T sensor; ``measure(data, out)`` writes h_e (6,) at the ee point, world frame."""

    def __init__(self, model: mujoco.MjModel, arm: ArmIndices, *, compiled: bool | None = None) -> None:
        self.arm = arm
        self.compiled = HAVE_NUMBA if compiled is None else bool(compiled)
        self._fs = slice(arm.ft_force_adr, arm.ft_force_adr + 3)
        self._ts = slice(arm.ft_torque_adr, arm.ft_torque_adr + 3)
        hand = arm.hand_body
        self.mass = float(model.body_mass[hand])
        self.inertia_diag = model.body_inertia[hand].copy()  # principal axes = the ximat frame
        self.inertia_local = np.diag(self.inertia_diag)
        self.root = int(model.body_rootid[hand])
        # the compensation is only exact for a leaf body: nothing may hang below the hand
        children = [b for b in range(model.nbody) if model.body_parentid[b] == hand and b != hand]
        if children:
            raise ValueError("the wrist F/T compensation assumes the hand body has no child bodies")

    def external_wrench(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Environment's force and moment on the hand (world frame, moment about the hand COM), and the COM."""
        arm = self.arm
        rot = data.site_xmat[arm.ft_site].reshape(3, 3)
        f_int = rot @ data.sensordata[arm.ft_force_adr : arm.ft_force_adr + 3]
        t_int_site = rot @ data.sensordata[arm.ft_torque_adr : arm.ft_torque_adr + 3]
        hand = arm.hand_body
        com = data.xipos[hand]
        lever = com - data.subtree_com[self.root]
        omega, v_o = data.cvel[hand, :3], data.cvel[hand, 3:]
        alpha, a_o = data.cacc[hand, :3], data.cacc[hand, 3:]
        v_com = v_o + _cross(omega, lever)
        # classical COM acceleration minus gravity (MuJoCo's cacc carries -g from the world body)
        a_com = a_o + _cross(alpha, lever) + _cross(omega, v_com)
        ximat = data.ximat[hand].reshape(3, 3)
        inertia = ximat @ self.inertia_local @ ximat.T
        f_ext = self.mass * a_com - f_int
        t_int_com = t_int_site + _cross(data.site_xpos[arm.ft_site] - com, f_int)
        t_ext_com = inertia @ alpha + _cross(omega, inertia @ omega) - t_int_com
        return f_ext, t_ext_com, com

    def measure(self, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """h_e: wrench the hand exerts on the environment, about the ee point, world frame (noise-free)."""
        if not self.compiled:
            return self.measure_numpy(data, out)
        _wrench_kernel(*self.views(data), out)
        return out

    def _make_views(self, data: mujoco.MjData) -> tuple:
        arm, hand = self.arm, self.arm.hand_body
        return (
            data.sensordata[self._fs], data.sensordata[self._ts], data.site_xmat[arm.ft_site],
            data.site_xpos[arm.ft_site], data.site_xpos[arm.ee_site], data.xipos[hand], data.ximat[hand],
            self.inertia_diag, data.subtree_com[self.root], data.cvel[hand], data.cacc[hand], self.mass,
        )  # fmt: skip

    def measure_numpy(self, data: mujoco.MjData, out: np.ndarray) -> np.ndarray:
        """Readable reference for :meth:`measure`."""
        f_ext, t_ext_com, com = self.external_wrench(data)
        out[:3] = -f_ext
        out[3:] = -(t_ext_com + _cross(com - data.site_xpos[self.arm.ee_site], f_ext))
        return out


class MeasuredState:
    """A second MjData holding the *measured* arm state, with what the controller needs recomputed."""

    def __init__(self, model: mujoco.MjModel, arm: ArmIndices) -> None:
        self.model = model
        self.arm = arm
        self.data = mujoco.MjData(model)

    def update(self, true_data: mujoco.MjData, qpos_noise: np.ndarray, qvel_noise: np.ndarray) -> mujoco.MjData:
        m, d = self.model, self.data
        d.qpos[:] = true_data.qpos
        d.qvel[:] = true_data.qvel
        d.qpos[self.arm.qpos] += qpos_noise
        d.qvel[self.arm.dof] += qvel_noise
        # position- and velocity-dependent quantities only: no collision detection, no constraints
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_makeM(m, d)  # composite rigid body inertia plus armature
        mujoco.mj_comVel(m, d)
        mujoco.mj_passive(m, d)
        mujoco.mj_rne(m, d, 0, d.qfrc_bias)
        return d
