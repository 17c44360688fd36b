"""InteractionEnv: the Gymnasium env every task shares (action modes, substep loop, metrics, safety).

Data flows one way: action -> goal update (x_d) -> ``frame_skip`` physics steps of
[measure state -> impedance law -> torque saturation -> mj_step] -> observation, reward, info.
A task (``impedance_gym.tasks``) supplies the scene file, its own kwargs, observation part,
success test and reward; it never touches the controller.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from impedance_gym import rotations as rot
from impedance_gym import stepmath
from impedance_gym.controller import BACKENDS, ORIENTATION_MODES, ImpedanceController, ImpedanceGains
from impedance_gym.rendering import MAX_FRAME_SIZE, RENDER_MODES, EnvRenderer
from impedance_gym.robot import READY_QPOS, ArmIndices, asset_path
from impedance_gym.sensing import MeasuredState, WristForceTorqueSensor
from impedance_gym.substeps import BAD_STATE_WARNINGS, SubstepRunner, state_is_sane

ACTION_MODES = ("goal_delta", "goal_absolute", "variable_impedance")
REWARD_TYPES = ("dense", "sparse")
MAX_GOAL_STEP = 0.01  # m per env step at |action| = 1 (goal_delta)
MAX_GOAL_ROTATION_STEP = 0.05  # rad per env step at |action| = 1
MAX_GOAL_OFFSET = 0.10  # m: x_d is kept within this distance of the hand
MAX_GOAL_ANGLE = 0.5  # rad: and within this angle of the hand's orientation
GOAL_ABSOLUTE_ANGLE = math.pi  # goal_absolute: a[3:6] * pi is a rotation vector from the task's nominal orientation
SUCCESS_BONUS = 10.0  # dense reward on the success step
# weight of the per-step torque penalty: at most 0.1 per step, so that saturating now and then (contact impacts)
# costs less than the task's shaping pays, while saturating for a whole episode (pushing into the desk) costs more
CTRL_WEIGHT = 0.1
GRASP_POSITION_TOLERANCE = 0.01  # m
GRASP_ANGLE_TOLERANCE = 0.25  # rad
STIFFNESS_SCALE_RANGE = (0.25, 4.0)  # variable_impedance: K_P scale per axis, log-uniform in the action
# Layout of the observation part every task shares; tasks append theirs (see each task's docstring).
OBS = {
    "qpos": slice(0, 7),
    "qvel": slice(7, 14),
    "hand_pos": slice(14, 17),
    "hand_quat": slice(17, 21),
    "hand_linvel": slice(21, 24),
    "hand_angvel": slice(24, 27),
    "goal_rel_pos": slice(27, 30),
    "goal_rel_rot": slice(30, 33),
    "wrench": slice(33, 39),
}
N_COMMON_OBS = 39


# -- kwarg validation, shared by every task --------------------------------------------------------
def check_choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def check_nonnegative(name: str, value: Any, *, positive: bool = False, upper: float | None = None) -> float:
    """A finite number >= 0 (> 0 if ``positive``) and, if given, <= ``upper``; else ValueError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (positive and v == 0) or (upper is not None and v > upper):
        low = "(0" if positive else "[0"
        allowed = f"in {low}, {upper}]" if upper is not None else ("finite and > 0" if positive else "finite and >= 0")
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return v


def check_range(name: str, value: Any, *, positive: bool = False) -> tuple[float, float]:
    """A float, or a (low, high) pair sampled uniformly per reset; returned as (low, high)."""
    if np.ndim(value) == 0:
        v = check_nonnegative(name, value, positive=positive)
        return v, v
    if len(value) != 2:
        raise ValueError(f"{name} must be a number or a (low, high) pair, got {value!r}")
    low = check_nonnegative(f"{name}[0] (low)", value[0], positive=positive)
    high = check_nonnegative(f"{name}[1] (high)", value[1], positive=positive)
    if low > high:
        raise ValueError(f"{name} must satisfy low <= high, got {value!r}")
    return low, high


def check_vector(name: str, value: Any, size: int, *, upper: float | None = None) -> np.ndarray:
    """``size`` finite numbers >= 0 (each <= ``upper`` if given); else ValueError naming it."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from None
    if v.shape != (size,) or not np.all(np.isfinite(v)) or np.any(v < 0) or (upper is not None and np.any(v > upper)):
        allowed = f"in [0, {upper}]" if upper is not None else "finite and >= 0"
        raise ValueError(f"{name} must be {size} numbers {allowed}, got {value!r}")
    return v


# Docstring rows every task shares; a task's class docstring holds the placeholders, filled in by
# InteractionEnv.__init_subclass__ (one source for the shared observation layout and common kwargs).
SHARED_OBSERVATION_ROWS = (
    "| 0-6 | joint positions s0, s1, e0, e1, w0, w1, w2 | rad |",
    "| 7-13 | joint velocities | rad/s |",
    "| 14-16 | hand (probe tip) position | m, world |",
    "| 17-20 | hand orientation quaternion (w, x, y, z) | world |",
    "| 21-23 | hand linear velocity | m/s, world |",
    "| 24-26 | hand angular velocity | rad/s, world |",
    "| 27-29 | x_d position relative to the hand | m, hand frame |",
    "| 30-32 | x_d orientation relative to the hand (rotation vector) | rad, hand frame |",
    "| 33-38 | measured wrench h_e (force, moment about the probe tip) the hand exerts | N, N m, world |",
)
COMMON_ARGUMENT_ROWS = (
    '| ``action_mode`` | "goal_delta" | "goal_delta", "goal_absolute", "variable_impedance" |',
    '| ``reward_type`` | "dense" | "dense" or "sparse" |',
    "| ``ft_noise_std`` | 0.0 | std of Gaussian noise on each wrench component (N, N m) |",
    "| ``joint_noise_std`` | 0.0 | std of Gaussian noise on measured q (rad) and qd (rad/s) |",
    '| ``orientation_error`` | "quaternion" | "quaternion" or "euler" (ZYX) |',
    '| ``controller_backend`` | None | "numba" (default if installed) or "numpy" |',
    "| ``frame_skip`` | 20 | physics steps (1 ms) per env step: policy at 50 Hz |",
    "| ``max_force`` | 50.0 | contact force limit (N, true wrist force at any physics step); exceeding it ends "
    "the episode, not a success (no bonus), ``info['force_limit_exceeded']``; None: no limit |",
    '| ``render_mode`` | None | None, "rgb_array", "depth_array" (metres) or "human" (a MuJoCo window; needs a '
    "display) |",
    f"| ``width``, ``height`` | 480, 360 | frame or window size in pixels, each 1 to {MAX_FRAME_SIZE} |",
    '| ``camera_name`` or ``camera_id`` | "overview" | a camera of the scene by name (``camera``: an alias) or '
    "id (-1: MuJoCo's free camera); see :mod:`impedance_gym.rendering` |",
)


def _pose(mat9: np.ndarray, pos: np.ndarray) -> np.ndarray:
    pose = np.zeros((4, 4))
    pose[:3, :3] = mat9.reshape(3, 3)
    pose[:3, 3] = pos
    pose[3, 3] = 1.0
    return pose


class InteractionEnv(gym.Env):
    """Shared machinery; concrete tasks subclass it (see :class:`impedance_gym.tasks.button.ButtonPressEnv`)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}
    scene_file: str = ""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.__doc__:
            indent = "\n    "
            cls.__doc__ = (cls.__doc__.replace("{shared observation rows}", indent.join(SHARED_OBSERVATION_ROWS))
                           .replace("{common argument rows}", indent.join(COMMON_ARGUMENT_ROWS)))
    task_obs_size: int = 0

    def __init__(
        self,
        *,
        action_mode: str = "goal_delta",
        reward_type: str = "dense",
        ft_noise_std: float = 0.0,
        joint_noise_std: float = 0.0,
        orientation_error: str = "quaternion",
        controller_backend: str | None = None,
        frame_skip: int = 20,
        max_force: float | None = 50.0,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        camera: str | None = None,
        camera_name: str | None = None,
        camera_id: int | None = None,
    ) -> None:
        self.action_mode = check_choice("action_mode", action_mode, ACTION_MODES)
        self.reward_type = check_choice("reward_type", reward_type, REWARD_TYPES)
        self.ft_noise_std = check_nonnegative("ft_noise_std", ft_noise_std)
        self.joint_noise_std = check_nonnegative("joint_noise_std", joint_noise_std)
        self.max_force = math.inf if max_force is None else check_nonnegative("max_force", max_force, positive=True)
        check_choice("orientation_error", orientation_error, ORIENTATION_MODES)
        if controller_backend is not None:
            check_choice("controller_backend", controller_backend, BACKENDS)
        if not isinstance(frame_skip, (int, np.integer)) or frame_skip < 1:
            raise ValueError(f"frame_skip must be a positive integer, got {frame_skip!r}")
        if render_mode is not None:
            check_choice("render_mode", render_mode, tuple(self.metadata["render_modes"]))
        self.frame_skip = int(frame_skip)
        self.render_mode = render_mode

        self.model = mujoco.MjModel.from_xml_path(str(asset_path(self.scene_file)))
        self.data = mujoco.MjData(self.model)
        self._renderer = EnvRenderer(self.model, self.data, render_mode, width, height, camera_name=camera_name,
                                     camera_id=camera_id, camera=camera)  # fmt: skip
        self.arm = ArmIndices.from_model(self.model)
        self.base_gains = ImpedanceGains()
        self.controller = ImpedanceController(
            self.model, self.arm, self.base_gains, orientation=orientation_error, backend=controller_backend
        )
        self.sensor = WristForceTorqueSensor(self.model, self.arm)
        self.ready_rotation = self._ready_hand_rotation()
        self.measured = MeasuredState(self.model, self.arm)
        self.dt = self.model.opt.timestep * self.frame_skip
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}

        self.goal_pos = np.zeros(3)
        self.goal_mat = np.eye(3).reshape(9)
        self.wrench = np.zeros(6)  # last measured h_e (noise-free part)
        self._measured_wrench = np.zeros(6)
        self._last_obs: np.ndarray | None = None
        self._kp_scale = np.ones(6)
        self._potential = 0.0
        self._runner: SubstepRunner | None = None
        self.qpos_max = np.zeros(0)

        self._grasp = self._grasp_indices()
        self._nominal_quat = rot.mat_to_quat(np.ascontiguousarray(self.nominal_goal_rotation()).reshape(9))
        self.grasped = False
        self.action_space = self._make_action_space()
        self._action_low = self.action_space.low.astype(np.float64)
        self._action_high = self.action_space.high.astype(np.float64)
        n_obs = N_COMMON_OBS + self.task_obs_size
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)

    def joint_addresses(self, name: str) -> tuple[int, int, int]:
        """(joint id, qpos address, dof address) of a task joint."""
        joint = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if joint < 0:
            raise ValueError(f"{self.scene_file} has no joint {name!r}")
        return joint, int(self.model.jnt_qposadr[joint]), int(self.model.jnt_dofadr[joint])

    def sample(self, value_range: tuple[float, float]) -> float:
        """A kwarg range sampled uniformly from the env's RNG (a fixed value when low == high)."""
        low, high = value_range
        return float(self.np_random.uniform(low, high)) if high > low else low

    def _grasp_indices(self) -> tuple[int, int, int] | None:
        """(handle body, grasp site, weld equality) ids, or None for tasks without grasping."""
        if not self.grasp_body:
            return None
        m = self.model
        ids = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.grasp_body),
               mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, self.grasp_site),
               mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp"))
        if min(ids) < 0 or int(m.eq_type[ids[2]]) != int(mujoco.mjtEq.mjEQ_WELD):
            raise ValueError(f"{self.scene_file} needs body {self.grasp_body!r}, site {self.grasp_site!r} and a "
                             "weld equality named 'grasp' between 'hand' and that body")
        return ids

    def _update_grasp(self, command: float) -> None:
        """Engage the weld at the current relative pose, or release it (see grasp_body)."""
        if self._grasp is None:
            return
        m, d = self.model, self.data
        body, site, eq = self._grasp
        if command > 0.0 and not self.grasped:
            tip, handle = d.site_xpos[self.arm.ee_site], d.site_xpos[site]
            z_hand, z_handle = d.site_xmat[self.arm.ee_site][2::3], d.site_xmat[site][2::3]
            angle = math.acos(min(1.0, max(-1.0, float(z_hand @ z_handle))))
            if math.dist(tip, handle) <= GRASP_POSITION_TOLERANCE and angle <= GRASP_ANGLE_TOLERANCE:
                hand = self.arm.hand_body
                r_hand = d.xmat[hand].reshape(3, 3)
                # MuJoCo's weld: eq_data[3:6] is the weld point (body2's anchor, eq_data[0:3]) in body1's frame
                anchor = d.xpos[body] + d.xmat[body].reshape(3, 3) @ m.eq_data[eq, 0:3]
                m.eq_data[eq, 3:6] = r_hand.T @ (anchor - d.xpos[hand])
                m.eq_data[eq, 6:10] = rot.mat_to_quat((r_hand.T @ d.xmat[body].reshape(3, 3)).reshape(9))
                d.eq_active[eq] = 1
                self.grasped = True
        elif command <= 0.0 and self.grasped:
            d.eq_active[eq] = 0
            self.grasped = False

    def _ready_hand_rotation(self) -> np.ndarray:
        scratch = mujoco.MjData(self.model)
        scratch.qpos[self.arm.qpos] = READY_QPOS
        mujoco.mj_kinematics(self.model, scratch)
        return scratch.site_xmat[self.arm.ee_site].reshape(3, 3).copy()

    # -- spaces -----------------------------------------------------------------------------------
    def _make_action_space(self) -> spaces.Box:
        # goal_delta and goal_absolute (normalised onto the task box): 6-D; variable_impedance adds 6 K_P scales
        # grasping tasks append one grasp command (> 0: close the hand) as the last element
        size = (12 if self.action_mode == "variable_impedance" else 6) + (1 if self.grasp_body else 0)
        return spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)

    # -- task interface (overridden by tasks) -----------------------------------------------------
    def task_box(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame box for goal_absolute positions (also bounds x_d in goal_delta)."""
        raise NotImplementedError

    def nominal_goal_rotation(self) -> np.ndarray:
        """Fixed reference orientation (3x3) for goal_absolute rotation vectors: the ready hand orientation."""
        return self.ready_rotation.copy()

    def task_reset(self) -> dict[str, Any]:
        raise NotImplementedError

    # qpos addresses whose running maximum over every physics step the env records in ``qpos_max``
    tracked_qpos: np.ndarray = np.zeros(0, dtype=np.int64)
    # Grasping tasks name the handle body and its grasp frame (a site); the scene holds an inactive weld
    # equality "grasp" between body "hand" and that body. The grasp is idealised: with the grasp command
    # on, the weld engages at the current relative pose once the probe tip (site ee) is within
    # GRASP_POSITION_TOLERANCE of the grasp site and the hand's z axis within GRASP_ANGLE_TOLERANCE of the
    # site's z axis; with the command off it releases.
    # The held part must not be rigid in translation: with a rigid constraint the force feedback of the
    # impedance law iterates with factor I - Lambda/M_d per physics step (the wrench is sampled one step
    # late), unstable for Lambda > 2 M_d, and Baxter's translational Lambda is 3-11 kg. Scenes give the
    # grasped part translational compliance, like gripper pads (see assets/knob_turn.xml).
    grasp_body: str | None = None
    grasp_site: str | None = None

    def potential(self) -> float:
        """Phi of the dense reward: grows along the task's intended progress (approach, grasp/press, ...)."""
        raise NotImplementedError

    def task_evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        """(penalty terms >= 0 subtracted from the dense reward, task info holding 'is_success')."""
        raise NotImplementedError

    def _dense_reward(self, success: bool, penalties: dict[str, float]) -> tuple[float, dict[str, float]]:
        """Potential-based shaping (Ng et al. 1999) plus the success bonus and a bounded torque penalty.

        ``reward = (Phi_t - Phi_t-1) + SUCCESS_BONUS * success - ctrl - sum(penalties)``: the shaping
        telescopes over an episode, so no state can be farmed by staying in it; ``ctrl`` =
        CTRL_WEIGHT min(1, max(0, max_torque_ratio - 0.9)) for commanding beyond 90 % of a peak torque.
        """
        potential = self.potential()
        terms = {
            "shaping": potential - self._potential,
            "success": float(success),
            "ctrl": CTRL_WEIGHT * min(1.0, max(0.0, self.max_torque_ratio_step - 0.9)),
            **penalties,
        }
        self._potential = potential
        reward = terms["shaping"] + SUCCESS_BONUS * terms["success"] - terms["ctrl"] - sum(penalties.values())
        terms["potential"] = potential
        return reward, terms

    # -- Gymnasium API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)  # also makes every equality its model default (the grasp weld: off)
        self.grasped = False
        task_info = self.task_reset()
        d.qpos[self.arm.qpos] = READY_QPOS + self.np_random.uniform(-0.02, 0.02, size=7)
        mujoco.mj_forward(m, d)
        site = self.arm.ee_site
        self.goal_pos[:] = d.site_xpos[site]
        self.goal_mat[:] = d.site_xmat[site]
        self._kp_scale[:] = 1.0
        self.controller.gains = self.base_gains
        self.qpos_max = d.qpos[self.tracked_qpos].copy()
        self.sensor.measure(d, self.wrench)
        self._measured_wrench[:] = self.wrench
        self.peak_force = 0.0
        self.max_torque_ratio = 0.0
        self.max_torque_ratio_step = 0.0
        self.torque_saturated = False
        self.unstable = False
        obs = self._observation()
        self._last_obs = obs
        self._potential = self.potential()
        if self.render_mode == "human":
            self.render()
        return obs, self._info(task_info, step_ratio=0.0, saturated=False)

    def step(self, action):
        if self.unstable:
            raise RuntimeError("the episode ended with unstable physics; call reset()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        # finite actions outside the box are clipped to it (documented)
        clipped = np.empty_like(action)
        if not stepmath.clip_finite(action, self._action_low, self._action_high, clipped):
            raise ValueError(f"action must be finite (no NaN/Inf), got {action}")
        self._apply_action(clipped)
        step_ratio, saturated = self._simulate()
        if self.unstable:
            info = self._info({}, step_ratio=step_ratio, saturated=saturated)
            info["unstable"] = True
            info["is_success"] = False
            return self._last_obs.copy(), 0.0, False, True, info
        obs = self._observation()
        self._last_obs = obs
        penalties, task_info = self.task_evaluate()
        # a contact force beyond max_force (the button or the door would break) ends the episode as a failure
        exceeded = self.peak_force > self.max_force
        if exceeded:
            task_info["is_success"] = False
        # no extra penalty: ending the episode forfeits the success bonus and the rest of the shaping, so a
        # slam earns less than a gentle success, while an extra cliff at the limit stalled PPO at a hover
        reward, terms = self._dense_reward(bool(task_info["is_success"]), penalties)
        if self.reward_type == "sparse":
            reward = float(task_info["is_success"])
        info = self._info(task_info, step_ratio=step_ratio, saturated=saturated)
        info.update({f"reward_{k}": v for k, v in terms.items()})
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(task_info["is_success"]) or exceeded, False, info

    # -- goal update ------------------------------------------------------------------------------
    def _apply_action(self, action: np.ndarray) -> None:
        if self._grasp is not None:
            self._update_grasp(float(action[-1]))
        if self.action_mode == "variable_impedance":
            lo, hi = STIFFNESS_SCALE_RANGE
            self._kp_scale[:] = np.exp(np.log(lo) + (action[6:12] + 1.0) * 0.5 * (np.log(hi) - np.log(lo)))
            self.controller.gains = self.base_gains.scaled_stiffness(self._kp_scale)
        mode = stepmath.GOAL_ABSOLUTE if self.action_mode == "goal_absolute" else stepmath.GOAL_DELTA
        d, site = self.data, self.arm.ee_site
        low, high = self.task_box()
        stepmath.update_goal(mode, action, self.goal_pos, self.goal_mat, d.site_xpos[site], d.site_xmat[site],
                             low, high, self._nominal_quat, MAX_GOAL_STEP, MAX_GOAL_ROTATION_STEP,
                             MAX_GOAL_OFFSET, MAX_GOAL_ANGLE, GOAL_ABSOLUTE_ANGLE)

    def set_goal(self, pos: np.ndarray, rotation: np.ndarray) -> None:
        """Set x_d, kept inside the task box and within MAX_GOAL_OFFSET / MAX_GOAL_ANGLE of the hand."""
        d, site = self.data, self.arm.ee_site
        low, high = self.task_box()
        quat = rot.mat_to_quat(np.ascontiguousarray(rotation, dtype=float).reshape(9))
        stepmath.set_goal(np.asarray(pos, dtype=float), quat, self.goal_pos, self.goal_mat, d.site_xpos[site],
                          d.site_xmat[site], low, high, MAX_GOAL_OFFSET, MAX_GOAL_ANGLE)

    # -- the substep loop (hot path) --------------------------------------------------------------
    def _simulate(self) -> tuple[float, bool]:
        n = self.frame_skip
        ft_noise = self.np_random.normal(0.0, self.ft_noise_std, size=(n, 6)) if self.ft_noise_std else None
        q_noise = self.np_random.normal(0.0, self.joint_noise_std, size=(n, 2, 7)) if self.joint_noise_std else None
        if self.controller.backend == "numba":
            if self._runner is None:
                self._runner = SubstepRunner(self)
            result = self._runner.run(n, q_noise, ft_noise, self.tracked_qpos, self.qpos_max)
        else:
            result = self._simulate_python(n, q_noise, ft_noise)
        step_ratio, saturated, peak, unstable = result
        self.unstable = unstable
        self.peak_force = max(self.peak_force, peak)
        self.max_torque_ratio_step = step_ratio
        self.max_torque_ratio = max(self.max_torque_ratio, step_ratio)
        self.torque_saturated = self.torque_saturated or saturated
        return step_ratio, saturated

    def _simulate_python(self, n: int, q_noise, ft_noise) -> tuple[float, bool, float, bool]:
        """Reference substep loop (the compiled one in impedance_gym.substeps does the same)."""
        m, d = self.model, self.data
        ctrl = self.controller
        act = self.arm.actuator
        step_ratio, saturated, peak = 0.0, False, 0.0
        wrench, measured_wrench = self.wrench, self._measured_wrench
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

    # -- observation and info ---------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        """Measured state; see the task class docstring for the element-by-element layout."""
        m, d, site = self.model, self.data, self.arm.ee_site
        if self.joint_noise_std:
            noise = self.np_random.normal(0.0, self.joint_noise_std, size=(2, 7))
            src = self.measured.update(d, noise[0], noise[1])
        else:
            src = d
        obs = np.empty(self.observation_space.shape[0])
        twist = np.empty(6)
        mujoco.mj_objectVelocity(m, src, mujoco.mjtObj.mjOBJ_SITE, site, twist, 0)
        hand_pos, hand_mat = src.site_xpos[site], src.site_xmat[site]
        stepmath.common_observation(obs, src.qpos[self.arm.qpos], src.qvel[self.arm.dof], hand_pos, hand_mat, twist,
                                    self.goal_pos, self.goal_mat, self._measured_wrench)
        obs[N_COMMON_OBS:] = self.task_observation_from(hand_pos, hand_mat.reshape(3, 3))
        return obs

    def task_observation_from(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def hand_pose(self) -> np.ndarray:
        """The hand (probe tip, site ee) pose, 4x4 world frame."""
        d, site = self.data, self.arm.ee_site
        return _pose(d.site_xmat[site], d.site_xpos[site])

    def goal_pose(self) -> np.ndarray:
        """x_d, 4x4 world frame."""
        return _pose(self.goal_mat, self.goal_pos)

    def _info(self, task_info: dict[str, Any], *, step_ratio: float, saturated: bool) -> dict[str, Any]:
        info = {
            "ee_wrench": self._measured_wrench.copy(),
            "peak_force": float(self.peak_force),
            "max_torque_ratio": float(step_ratio),
            "episode_max_torque_ratio": float(self.max_torque_ratio),
            "torque_saturated": bool(saturated),
            "goal_pose": self.goal_pose(),
            "ee_pose": self.hand_pose(),
            "joint_torque": self.data.ctrl[self.arm.actuator].copy(),
            "stiffness_scale": self._kp_scale.copy(),
            "unstable": bool(self.unstable),
            "time": float(self.data.time),
            "grasped": bool(self.grasped),
            "force_limit_exceeded": bool(self.peak_force > self.max_force),
        }
        info.update(task_info)
        return info

    # -- rendering --------------------------------------------------------------------------------
    def render(self):
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()

    def __getstate__(self):
        return self.__dict__.copy()  # the EnvRenderer pickles without its GL context; a copy makes its own
