"""The simulation: model, data, measured state, controller, sensor and buffers; runs n physics steps.

One physics step is [measure state -> impedance law (thesis Algorithms 2-3) -> torque saturation ->
mj_step -> wrist F/T measurement]. :meth:`Simulation.run` does ``n`` of them, with the compiled loop
(:mod:`impedance_gym.substeps`) when the controller backend is ``"numba"`` and the readable Python loop
otherwise (the reference the compiled one is tested against). It knows nothing of tasks, actions or
rewards: the env composes a task and a simulation.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from impedance_gym.controller import ImpedanceController, ImpedanceGains
from impedance_gym.robot import READY_QPOS, ArmIndices
from impedance_gym.se3_scalar import quat_from_mat9
from impedance_gym.sensing import MeasuredState, WristForceTorqueSensor
from impedance_gym.substeps import BAD_STATE_WARNINGS, CompiledLoop, state_is_sane


def pose_matrix(mat9: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """4x4 homogeneous pose from a row-major rotation (9,) and a position (3,)."""
    pose = np.zeros((4, 4))
    pose[:3, :3] = mat9.reshape(3, 3)
    pose[:3, 3] = pos
    pose[3, 3] = 1.0
    return pose


class WeldGrasp:
    """An idealised grasp: a weld equality ``grasp`` between body ``hand`` and a task's handle body.

    With the grasp command on, the weld engages at the current relative pose once the probe tip (site
    ``ee``) is within ``position_tolerance`` of the grasp site and the hand's z axis within
    ``angle_tolerance`` of the site's z axis; with the command off it releases. The held part must not
    be rigid in translation: with a rigid constraint the force feedback of the impedance law iterates
    with the factor I - Lambda/M_d per physics step (the wrench is sampled one step late), unstable for
    Lambda > 2 M_d, and Baxter's translational Lambda is 3-11 kg. Scenes give the grasped part
    translational compliance, like gripper pads (see ``assets/knob_turn.xml``).
    """

    def __init__(self, model: mujoco.MjModel, arm: ArmIndices, body: str, site: str, position_tolerance: float,
                 angle_tolerance: float, scene: str = "the scene") -> None:  # fmt: skip
        self.model, self.arm = model, arm
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        self.equality = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp")
        if min(self.body, self.site, self.equality) < 0 or int(model.eq_type[self.equality]) != int(
                mujoco.mjtEq.mjEQ_WELD):  # fmt: skip
            raise ValueError(f"{scene} needs body {body!r}, site {site!r} and a weld equality named 'grasp' "
                             "between 'hand' and that body")  # fmt: skip
        self.position_tolerance = float(position_tolerance)
        self.angle_tolerance = float(angle_tolerance)
        self.engaged = False

    def command(self, data: mujoco.MjData, command: float) -> None:
        """Engage the weld (command > 0, hand at the handle) at the current relative pose, or release it."""
        m, d, eq = self.model, data, self.equality
        if command > 0.0 and not self.engaged:
            tip, handle = d.site_xpos[self.arm.ee_site], d.site_xpos[self.site]
            z_hand, z_handle = d.site_xmat[self.arm.ee_site][2::3], d.site_xmat[self.site][2::3]
            angle = math.acos(min(1.0, max(-1.0, float(z_hand @ z_handle))))
            if math.dist(tip, handle) <= self.position_tolerance and angle <= self.angle_tolerance:
                hand, body = self.arm.hand_body, self.body
                r_hand = d.xmat[hand].reshape(3, 3)
                # MuJoCo's weld: eq_data[3:6] is the weld point (body2's anchor, eq_data[0:3]) in body1's frame
                anchor = d.xpos[body] + d.xmat[body].reshape(3, 3) @ m.eq_data[eq, 0:3]
                m.eq_data[eq, 3:6] = r_hand.T @ (anchor - d.xpos[hand])
                m.eq_data[eq, 6:10] = quat_from_mat9((r_hand.T @ d.xmat[body].reshape(3, 3)).reshape(9))
                d.eq_active[eq] = 1
                self.engaged = True
        elif command <= 0.0 and self.engaged:
            d.eq_active[eq] = 0
            self.engaged = False


class Simulation:
    """Owns the MuJoCo model and data, the measured state, the controller, the F/T sensor and the buffers.

    Buffers: x_d (``goal_pos`` (3,), ``goal_mat`` (9,), world), the noise-free wrench ``wrench`` and the
    one the law sees ``measured_wrench`` (6,), the running maxima ``qpos_max`` of the ``tracked_qpos``
    addresses over every physics step; episode monitors ``peak_force`` (N), ``max_torque_ratio``,
    ``torque_saturated`` and ``unstable``.
    """

    def __init__(self, model: mujoco.MjModel, *, orientation_error: str = "quaternion",
                 controller_backend: str | None = None, joint_noise: bool = False,
                 tracked_qpos: np.ndarray | None = None) -> None:  # fmt: skip
        self.model = model
        self.data = mujoco.MjData(model)
        self.arm = ArmIndices.from_model(model)
        self.base_gains = ImpedanceGains()
        self.controller = ImpedanceController(model, self.arm, self.base_gains, orientation=orientation_error,
                                              backend=controller_backend)  # fmt: skip
        self.sensor = WristForceTorqueSensor(model, self.arm)
        self.measured = MeasuredState(model, self.arm)
        self.noisy = bool(joint_noise)
        self.goal_pos = np.zeros(3)
        self.goal_mat = np.eye(3).reshape(9)
        self.wrench = np.zeros(6)
        self.measured_wrench = np.zeros(6)
        self.tracked_qpos = np.zeros(0, dtype=np.int64) if tracked_qpos is None else np.asarray(tracked_qpos,
                                                                                                 dtype=np.int64)
        self.qpos_max = np.zeros(len(self.tracked_qpos))
        self.peak_force = 0.0
        self.step_peak_force = 0.0  # max |force| over the last run's physics steps
        self.max_torque_ratio = 0.0
        self.step_torque_ratio = 0.0
        self.step_saturated = False
        self.torque_saturated = False
        self.unstable = False
        self.grasped = False  # the task's grasp (if any) is engaged
        self._loop: CompiledLoop | None = None

    # -- named accessors --------------------------------------------------------------------------
    @property
    def hand_pos(self) -> np.ndarray:
        return self.data.site_xpos[self.arm.ee_site]

    @property
    def hand_mat(self) -> np.ndarray:
        return self.data.site_xmat[self.arm.ee_site]

    def hand_pose(self) -> np.ndarray:
        return pose_matrix(self.hand_mat, self.hand_pos)

    def goal_pose(self) -> np.ndarray:
        return pose_matrix(self.goal_mat, self.goal_pos)

    def joint(self, name: str) -> tuple[int, int, int]:
        """(joint id, qpos address, dof address) of a named joint; ValueError if the scene lacks it."""
        joint = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if joint < 0:
            raise ValueError(f"the scene has no joint {name!r}")
        return joint, int(self.model.jnt_qposadr[joint]), int(self.model.jnt_dofadr[joint])

    def ready_hand_rotation(self) -> np.ndarray:
        """The hand orientation (3x3, world) at the arm's ready posture."""
        scratch = mujoco.MjData(self.model)
        scratch.qpos[self.arm.qpos] = READY_QPOS
        mujoco.mj_kinematics(self.model, scratch)
        return scratch.site_xmat[self.arm.ee_site].reshape(3, 3).copy()

    # -- episode ----------------------------------------------------------------------------------
    def reset_data(self) -> None:
        """MuJoCo's default state (every equality, the grasp weld included, at its model default: off)."""
        mujoco.mj_resetData(self.model, self.data)

    def start_episode(self, arm_qpos: np.ndarray) -> None:
        """Arm at ``arm_qpos`` and at rest, x_d = the hand's pose, K_P at its base value, monitors cleared."""
        m, d = self.model, self.data
        d.qpos[self.arm.qpos] = arm_qpos
        mujoco.mj_forward(m, d)
        self.goal_pos[:] = self.hand_pos
        self.goal_mat[:] = self.hand_mat
        self.controller.gains = self.base_gains
        self.qpos_max[:] = d.qpos[self.tracked_qpos]
        self.sensor.measure(d, self.wrench)
        self.measured_wrench[:] = self.wrench
        self.peak_force = 0.0
        self.step_peak_force = 0.0
        self.max_torque_ratio = 0.0
        self.step_torque_ratio = 0.0
        self.step_saturated = False
        self.torque_saturated = False
        self.unstable = False

    def run(self, n: int, q_noise: np.ndarray | None = None, ft_noise: np.ndarray | None = None) -> bool:
        """``n`` physics steps with noise samples (n, 2, 7) / (n, 6) or None; True if it stayed stable."""
        if self.controller.backend == "numba":
            if self._loop is None:
                self._loop = CompiledLoop(self)
            result = self._loop.run(n, q_noise, ft_noise)
        else:
            result = self._run_python(n, q_noise, ft_noise)
        step_ratio, saturated, peak, unstable = result
        self.unstable = unstable
        self.peak_force = max(self.peak_force, peak)
        self.step_peak_force = peak
        self.step_torque_ratio = step_ratio
        self.step_saturated = saturated
        self.max_torque_ratio = max(self.max_torque_ratio, step_ratio)
        self.torque_saturated = self.torque_saturated or saturated
        return not unstable

    def close(self) -> None:
        """Drop the compiled loop's binding (rebuilt on the next run)."""
        self._loop = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_loop"] = None  # raw pointers and addresses: a copy binds its own loop on its first run
        return state

    def _run_python(self, n: int, q_noise, ft_noise) -> tuple[float, bool, float, bool]:
        """Reference substep loop (the compiled one in impedance_gym.substeps does the same)."""
        m, d = self.model, self.data
        ctrl = self.controller
        act = self.arm.actuator
        step_ratio, saturated, peak = 0.0, False, 0.0
        wrench, measured_wrench = self.wrench, self.measured_wrench
        for i in range(n):
            mujoco.mj_step1(m, d)
            if ft_noise is not None:
                np.add(wrench, ft_noise[i], out=measured_wrench)
            else:
                measured_wrench[:] = wrench
            source = d if q_noise is None else self.measured.update(d, q_noise[i, 0], q_noise[i, 1])
            d.ctrl[act] = ctrl.torque(source, self.goal_pos, self.goal_mat, measured_wrench)
            mujoco.mj_step2(m, d)
            self.sensor.measure(d, wrench)
            r = ctrl.max_torque_ratio
            step_ratio = max(step_ratio, r)
            saturated = saturated or r > 1.0
            peak = max(peak, math.sqrt(wrench[0] ** 2 + wrench[1] ** 2 + wrench[2] ** 2))
            np.maximum(self.qpos_max, d.qpos[self.tracked_qpos], out=self.qpos_max)
            if not state_is_sane(d.qpos, d.qvel, d.warning.number, BAD_STATE_WARNINGS):
                return step_ratio, saturated, peak, True
        # after mj_step2 the kinematics lag the integrated state: refresh them for the observation
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        return step_ratio, saturated, peak, False
