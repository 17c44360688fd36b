"""InteractionEnv: the Gymnasium env every task shares; it composes a task and a simulation.

Data flows one way: policy -> action -> :class:`impedance_gym.actions.ActionMap` (x_d) ->
:meth:`impedance_gym.simulation.Simulation.run` (``frame_skip`` physics steps of [measure state ->
impedance law -> torque saturation -> mj_step]) -> the task's observation part, potential and
evaluation -> obs, reward, info. A task (:class:`impedance_gym.tasks.base.Task`) supplies the scene, its
kwargs, observation part, success test and reward terms; it never touches the controller.

Each registered id has its own env class (``ButtonPressEnv``, ...), made by
:func:`impedance_gym.registration.register_task`: it only names its task class and carries the task's
documentation (Gymnasium's convention: the class docstring is the documentation).
"""

from __future__ import annotations

import math
import textwrap
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from impedance_gym.actions import ACTION_MODES, MAX_GOAL_ANGLE, MAX_GOAL_OFFSET, ActionMap, action_space_doc
from impedance_gym.controller import BACKENDS, ORIENTATION_MODES
from impedance_gym.observations import N_COMMON_OBS, SHARED_OBSERVATION_ROWS, common_observation
from impedance_gym.rendering import MAX_FRAME_SIZE, RENDER_MODES, EnvRenderer
from impedance_gym.robot import READY_QPOS, load_model
from impedance_gym.simulation import Simulation, WeldGrasp
from impedance_gym.tasks.base import Task
from impedance_gym.validation import check_choice, check_int, check_nonnegative

REWARD_TYPES = ("dense", "sparse")
# how the optional safety costs are charged (``safety_cost``): "step" every step from that step's force / torque
# ratio; "peak" only when the episode's running maximum grows, so an episode pays at most the weight, once, for
# its peak (the quantity issue 9's targets judge: mean peak force and max torque ratio per episode)
SAFETY_COST_FORMS = ("step", "peak")
FT_NOISE_PER = ("physics_step", "control_step")  # how often the F/T noise is drawn (``ft_noise_per``)
SUCCESS_BONUS = 10.0  # dense reward on the success step
# weight of the per-step torque penalty: at most 0.1 per step, so that saturating now and then (contact impacts)
# costs less than the task's shaping pays, while saturating for a whole episode (pushing into the desk) costs more
CTRL_WEIGHT = 0.1
READY_QPOS_NOISE = 0.02  # rad: U(-0.02, 0.02) added to each arm joint at reset
FORCE_MARGIN = 2.0  # N allowed above the task's needed force before the optional force penalty starts
FORCE_SCALE = 10.0  # N of excess force at which the force penalty reaches its weight

COMMON_ARGUMENT_ROWS = (
    '| ``action_mode`` | "goal_delta" | "goal_delta", "goal_absolute", "variable_impedance" |',
    '| ``reward_type`` | "dense" | "dense" or "sparse" |',
    "| ``ft_noise_std`` | 0.0 | std of Gaussian noise on each wrench component (N, N m) |",
    '| ``ft_noise_per`` | "physics_step" | "physics_step": a fresh F/T noise sample every 1 ms physics step; '
    '"control_step": one sample per env step, held for its ``frame_skip`` physics steps (a 50 Hz sensor) |',
    "| ``joint_noise_std`` | 0.0 | std of Gaussian noise on measured q (rad) and qd (rad/s) |",
    '| ``orientation_error`` | "quaternion" | "quaternion" or "euler" (ZYX) |',
    '| ``controller_backend`` | None | "numba" (default if installed) or "numpy" |',
    "| ``frame_skip`` | 20 | physics steps (1 ms) per env step: policy at 50 Hz |",
    "| ``max_force`` | 50.0 | contact force limit (N, true wrist force at any physics step); exceeding it ends "
    "the episode, not a success (no bonus), ``info['force_limit_exceeded']``; None: no limit |",
    "| ``force_penalty`` | 0.0 | weight of the per-step cost ``force_penalty * min(1, max(0, F - F_need - 2 N) / "
    "10 N)`` for contact force F (max over the step's physics steps) beyond what the task needs (F_need, from "
    "its true properties; tasks that state none pay nothing); ``info['reward_force']`` |",
    "| ``torque_penalty`` | 0.0 | weight of the per-step cost ``torque_penalty * min(1, max(0, max_torque_ratio "
    "- 1))`` for commanding beyond the peak torques; ``info['reward_torque']`` |",
    '| ``safety_cost`` | "step" | how the two costs are charged: "step", every step from that step\'s F and ratio; '
    '"peak", by the growth of the episode\'s running maxima (the cost terms telescope to ``weight * min(1, ...)`` of '
    "the episode's peak: at most the weight per episode) |",
    "| ``max_goal_offset`` | 0.1 | m: x_d is kept this close to the hand, so the goal pushes at most K_P times it "
    "(15 N) |",
    "| ``max_goal_angle`` | 0.5 | rad: x_d's orientation is kept this close to the hand's (at most 75 N m) |",
    '| ``render_mode`` | None | None, "rgb_array", "depth_array" (metres) or "human" (a MuJoCo window; needs a '
    "display) |",
    f"| ``width``, ``height`` | 480, 360 | frame or window size in pixels, each 1 to {MAX_FRAME_SIZE} |",
    '| ``camera_name`` or ``camera_id`` | "overview" | a camera of the scene by name (``camera``: an alias) or '
    "id (-1: MuJoCo's free camera); see :mod:`impedance_gym.rendering` |",
)


def fill_docstring(doc: str | None, task_class: type[Task] | None = None) -> str | None:
    """A task docstring with the shared observation rows, the common argument rows and (given the task class)
    the action space section filled in."""
    if not doc:
        return doc
    indent = "\n    "
    doc = (doc.replace("{shared observation rows}", indent.join(SHARED_OBSERVATION_ROWS))
           .replace("{common argument rows}", indent.join(COMMON_ARGUMENT_ROWS)))  # fmt: skip
    if "{safety costs}" in doc:
        states_force = task_class is not None and task_class.needed_force is not Task.needed_force
        text = (f"Optional safety costs, 0 by default (costs, not shaping: they do not telescope): ``reward -= force + "
                f"torque`` with ``force = force_penalty * min(1, max(0, F - F_need - {FORCE_MARGIN:g} N) / "
                f"{FORCE_SCALE:g} N)`` (F the step's peak contact force, F_need ``Task.needed_force()`` from the "
                "true, hidden properties" + ("" if states_force else "; this task states none, so ``force_penalty`` "
                                             "charges nothing") + ") and ``torque = torque_penalty * min(1, max(0, "
                "max_torque_ratio - 1))`` for commanding beyond a peak torque; in ``info[\"reward_force\"]``, "
                "``[\"reward_torque\"]``; ``safety_cost=\"peak\"`` charges them by the growth of the episode's "
                "running maxima instead, so an episode pays each weight at most once, for its peak. The PPO "
                "baselines train with the weights of their configs (``baselines/configs/``) and are evaluated "
                "without them (``baselines/README.md``).")
        doc = doc.replace("{safety costs}", textwrap.fill(text, 108, break_on_hyphens=False).replace("\n", indent))
    if task_class is not None and "{action space}" in doc:
        text = action_space_doc(task_class.task_box, task_class.grasp is not None)
        doc = doc.replace("{action space}", text.replace("\n", indent))
    return doc


def _copied(info: dict[str, Any]) -> dict[str, Any]:
    """A new dict with new arrays: what the user keeps of one step never changes with the next."""
    return {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in info.items()}


class InteractionEnv(gym.Env):
    """Shared machinery; each registered id's class names its task (``task_class``)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}
    task_class: ClassVar[type[Task]]

    def __init__(
        self,
        *,
        action_mode: str = "goal_delta",
        reward_type: str = "dense",
        ft_noise_std: float = 0.0,
        ft_noise_per: str = "physics_step",
        joint_noise_std: float = 0.0,
        orientation_error: str = "quaternion",
        controller_backend: str | None = None,
        frame_skip: int = 20,
        max_force: float | None = 50.0,
        force_penalty: float = 0.0,
        torque_penalty: float = 0.0,
        safety_cost: str = "step",
        max_goal_offset: float = MAX_GOAL_OFFSET,
        max_goal_angle: float = MAX_GOAL_ANGLE,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        camera: str | None = None,
        camera_name: str | None = None,
        camera_id: int | None = None,
        **task_kwargs: Any,
    ) -> None:
        # the task's own kwargs first: an unknown kwarg is a TypeError from the task's signature
        self.task = self.task_class(**task_kwargs)
        self.action_mode = check_choice("action_mode", action_mode, ACTION_MODES)
        self.reward_type = check_choice("reward_type", reward_type, REWARD_TYPES)
        self.ft_noise_std = check_nonnegative("ft_noise_std", ft_noise_std)
        self.ft_noise_per = check_choice("ft_noise_per", ft_noise_per, FT_NOISE_PER)
        self.joint_noise_std = check_nonnegative("joint_noise_std", joint_noise_std)
        self.max_force = math.inf if max_force is None else check_nonnegative("max_force", max_force, positive=True)
        self.force_penalty = check_nonnegative("force_penalty", force_penalty, upper=100.0)
        self.torque_penalty = check_nonnegative("torque_penalty", torque_penalty, upper=100.0)
        self.safety_cost = check_choice("safety_cost", safety_cost, SAFETY_COST_FORMS)
        self._charged = [0.0, 0.0]  # "peak" form: the fractions of the two weights this episode has paid so far
        check_choice("orientation_error", orientation_error, ORIENTATION_MODES)
        if controller_backend is not None:
            check_choice("controller_backend", controller_backend, BACKENDS)
        self.frame_skip = check_int("frame_skip", frame_skip)
        if render_mode is not None:
            check_choice("render_mode", render_mode, tuple(self.metadata["render_modes"]))
        self.render_mode = render_mode

        model = load_model(self.task.scene_file)
        tracked = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in self.task.tracked_joints]
        if min(tracked, default=0) < 0:
            raise ValueError(f"{self.task.scene_file} lacks one of the tracked joints {self.task.tracked_joints}")
        self.sim = Simulation(model, orientation_error=orientation_error, controller_backend=controller_backend,
                              joint_noise=bool(self.joint_noise_std),
                              tracked_qpos=np.array([model.jnt_qposadr[j] for j in tracked], dtype=np.int64))
        spec = self.task.grasp
        self.grasp = None if spec is None else WeldGrasp(model, self.sim.arm, spec.body, spec.site,
                                                         spec.position_tolerance, spec.angle_tolerance,
                                                         self.task.scene_file)  # fmt: skip
        self._renderer = EnvRenderer(model, self.sim.data, render_mode, width, height, camera_name=camera_name,
                                     camera_id=camera_id, camera=camera)  # fmt: skip
        self.task.bind(self.sim)
        self.ready_rotation = self.sim.ready_hand_rotation()
        self.actions = ActionMap(self.action_mode, self.task.task_box,
                                 self.task.nominal_goal_rotation(self.ready_rotation), self.grasp is not None,
                                 max_offset=check_nonnegative("max_goal_offset", max_goal_offset, positive=True,
                                                              upper=1.0),
                                 max_angle=check_nonnegative("max_goal_angle", max_goal_angle, positive=True,
                                                             upper=math.pi))  # fmt: skip
        self.action_space = self.actions.space
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(N_COMMON_OBS + self.task.observation_size,),
                                            dtype=np.float64)  # fmt: skip
        self.dt = model.opt.timestep * self.frame_skip
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self._kp_scale = np.ones(6)
        self._potential = 0.0
        self._last_obs: np.ndarray | None = None
        self._last_info: dict[str, Any] | None = None
        self._episode_over = True  # until the first reset

    # -- Gymnasium's MujocoEnv surface --------------------------------------------------------------
    @property
    def model(self) -> mujoco.MjModel:
        return self.sim.model

    @property
    def data(self) -> mujoco.MjData:
        return self.sim.data

    @property
    def grasped(self) -> bool:
        return self.sim.grasped

    def hand_pose(self) -> np.ndarray:
        """The hand (probe tip, site ee) pose, 4x4 world frame."""
        return self.sim.hand_pose()

    def goal_pose(self) -> np.ndarray:
        """x_d, 4x4 world frame."""
        return self.sim.goal_pose()

    def set_goal(self, pos: np.ndarray, rotation: np.ndarray) -> None:
        """Set x_d (finite position (3,), rotation matrix (3, 3)), kept in the task box and near the hand."""
        sim = self.sim
        self.actions.set_goal(pos, rotation, sim.goal_pos, sim.goal_mat, sim.hand_pos, sim.hand_mat)

    # -- reward -----------------------------------------------------------------------------------
    def _dense_reward(self, success: bool, costs: dict[str, float]) -> tuple[float, dict[str, float]]:
        """Potential-based shaping (Ng et al. 1999) plus the success bonus and a bounded torque penalty.

        ``reward = (Phi_t - Phi_t-1) + SUCCESS_BONUS * success - ctrl - sum(costs)``: the shaping telescopes
        over an episode, so no state can be farmed by staying in it; ``ctrl`` = CTRL_WEIGHT min(1, max(0,
        max_torque_ratio - 0.9)) for commanding beyond 90 % of a peak torque; the optional safety costs
        ``force`` and ``torque`` (weights ``force_penalty``, ``torque_penalty``, 0 by default) charge contact
        force beyond what the task needs and commanded torque beyond the peak torques.
        """
        potential = self.task.potential()
        terms = {
            "shaping": potential - self._potential,
            "success": float(success),
            "ctrl": CTRL_WEIGHT * min(1.0, max(0.0, self.sim.step_torque_ratio - 0.9)),
            **costs,
            **self._safety_costs(),
        }
        self._potential = potential
        reward = (terms["shaping"] + SUCCESS_BONUS * terms["success"] - terms["ctrl"] - sum(costs.values())
                  - terms["force"] - terms["torque"])  # fmt: skip
        terms["potential"] = potential
        return reward, terms

    def _safety_costs(self) -> dict[str, float]:
        """The two optional costs of this step: ``weight * fraction`` with the fraction of this step ("step") or
        the growth of the episode's largest fraction so far ("peak"; the fractions are monotone in F and in the
        ratio, so the largest fraction is the episode peak's)."""
        sim = self.sim
        fractions = [0.0, 0.0]
        if self.force_penalty:
            needed = self.task.needed_force()
            if needed is not None:
                fractions[0] = min(1.0, max(0.0, (sim.step_peak_force - needed - FORCE_MARGIN) / FORCE_SCALE))
        if self.torque_penalty:
            fractions[1] = min(1.0, max(0.0, sim.step_torque_ratio - 1.0))
        if self.safety_cost == "peak":
            charged = self._charged
            self._charged = [max(f, c) for f, c in zip(fractions, charged, strict=True)]
            fractions = [new - old for new, old in zip(self._charged, charged, strict=True)]
        return {"force": self.force_penalty * fractions[0], "torque": self.torque_penalty * fractions[1]}

    # -- Gymnasium API ----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        sim = self.sim
        sim.reset_data()
        sim.grasped = False
        if self.grasp is not None:
            self.grasp.engaged = False
        reset_info = self.task.initialize_episode(sim.model, sim.data, self.np_random)
        sim.start_episode(READY_QPOS + self.np_random.uniform(-READY_QPOS_NOISE, READY_QPOS_NOISE, size=7))
        self._kp_scale[:] = 1.0
        self._charged = [0.0, 0.0]
        obs = self._observation()
        self._last_obs = obs
        self._potential = self.task.potential()
        costs, task_info = self.task.evaluate()
        info = {**self._info({**task_info, **reset_info}, step_ratio=0.0, saturated=False),
                "reward_shaping": 0.0, "reward_success": 0.0, "reward_ctrl": 0.0, "reward_force": 0.0,
                "reward_torque": 0.0,
                **{f"reward_{k}": 0.0 for k in costs}, "reward_potential": self._potential}  # fmt: skip
        self._last_info = info
        self._episode_over = False
        if self.render_mode == "human":
            self.render()
        return obs, _copied(info)

    def step(self, action):
        if self._last_info is None:
            raise RuntimeError("call reset() before step()")
        if self._episode_over:
            raise RuntimeError("the episode has ended (terminated, or unstable physics); call reset()")
        action = self.actions.checked(action)
        self._apply_action(action)
        if not self._simulate():
            # the last finite state's info, flagged: MuJoCo has reset the data after its bad-state warning
            info = {**_copied(self._last_info), "unstable": True, "is_success": False}
            self._episode_over = True
            return self._last_obs.copy(), 0.0, False, True, info
        obs = self._observation()
        self._last_obs = obs
        costs, task_info = self.task.evaluate()
        sim = self.sim
        # a contact force beyond max_force (the button or the door would break) ends the episode as a failure
        exceeded = sim.peak_force > self.max_force
        if exceeded:
            task_info["is_success"] = False
        # no extra penalty: ending the episode forfeits the success bonus and the rest of the shaping, so a
        # slam earns less than a gentle success, while an extra cliff at the limit stalled PPO at a hover
        reward, terms = self._dense_reward(bool(task_info["is_success"]), costs)
        if self.reward_type == "sparse":
            reward = float(task_info["is_success"])
        info = self._info(task_info, step_ratio=sim.step_torque_ratio, saturated=sim.step_saturated)
        info.update({f"reward_{k}": v for k, v in terms.items()})
        terminated = bool(task_info["is_success"]) or exceeded
        self._last_info = info  # a fresh dict per step (returned as it is; copied only if it is repeated)
        self._episode_over = terminated
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), terminated, False, info

    def _apply_action(self, action: np.ndarray) -> None:
        sim = self.sim
        command = self.actions.grasp_command(action)
        if command is not None:
            self.grasp.command(sim.data, command)
            sim.grasped = self.grasp.engaged
        scale = self.actions.stiffness_scale(action)
        if scale is not None:
            self._kp_scale[:] = scale
            sim.controller.gains = sim.base_gains.scaled_stiffness(self._kp_scale)
        self.actions.apply(action, sim.goal_pos, sim.goal_mat, sim.hand_pos, sim.hand_mat)

    def _simulate(self) -> bool:
        n = self.frame_skip
        ft_noise = None
        if self.ft_noise_std:
            if self.ft_noise_per == "control_step":  # one sample, held for the env step's n physics steps
                ft_noise = np.repeat(self.np_random.normal(0.0, self.ft_noise_std, size=(1, 6)), n, axis=0)
            else:
                ft_noise = self.np_random.normal(0.0, self.ft_noise_std, size=(n, 6))
        q_noise = self.np_random.normal(0.0, self.joint_noise_std, size=(n, 2, 7)) if self.joint_noise_std else None
        return self.sim.run(n, q_noise, ft_noise)

    # -- observation and info ---------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        """Measured state; see the env class docstring for the element-by-element layout."""
        sim = self.sim
        m, d, site = sim.model, sim.data, sim.arm.ee_site
        if self.joint_noise_std:
            noise = self.np_random.normal(0.0, self.joint_noise_std, size=(2, 7))
            src = sim.measured.update(d, noise[0], noise[1])
        else:
            src = d
        obs = np.empty(self.observation_space.shape[0])
        twist = np.empty(6)
        mujoco.mj_objectVelocity(m, src, mujoco.mjtObj.mjOBJ_SITE, site, twist, 0)
        hand_pos, hand_mat = src.site_xpos[site], src.site_xmat[site]
        common_observation(obs, src.qpos[sim.arm.qpos], src.qvel[sim.arm.dof], hand_pos, hand_mat, twist,
                           sim.goal_pos, sim.goal_mat, sim.measured_wrench)  # fmt: skip
        obs[N_COMMON_OBS:] = self.task.observation(hand_pos, hand_mat.reshape(3, 3))
        return obs

    def _info(self, task_info: dict[str, Any], *, step_ratio: float, saturated: bool) -> dict[str, Any]:
        sim = self.sim
        info = {
            "ee_wrench": sim.measured_wrench.copy(),
            "peak_force": float(sim.peak_force),
            "max_torque_ratio": float(step_ratio),
            "episode_max_torque_ratio": float(sim.max_torque_ratio),
            "torque_saturated": bool(saturated),
            "goal_pose": sim.goal_pose(),
            "ee_pose": sim.hand_pose(),
            "joint_torque": sim.data.ctrl[sim.arm.actuator].copy(),
            "stiffness_scale": self._kp_scale.copy(),
            "unstable": bool(sim.unstable),
            "time": float(sim.data.time),
            "grasped": bool(sim.grasped),
            "force_limit_exceeded": bool(sim.peak_force > self.max_force),
        }
        info.update(task_info)
        return info

    # -- rendering --------------------------------------------------------------------------------
    def render(self):
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()
        self.sim.close()
