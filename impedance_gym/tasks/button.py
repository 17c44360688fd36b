"""ButtonPress-v0: push a spring-loaded button to the end of its travel, then let it go."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from impedance_gym import se3
from impedance_gym.registration import register_task
from impedance_gym.rewards import tolerance
from impedance_gym.tasks.base import Experiment, ProgressMetric, SpringJoint, Task
from impedance_gym.validation import check_nonnegative, check_range, check_vector

BUTTON_NOMINAL_POS = np.array([0.62, 0.0, 0.70])  # world position of the button mount (desk top)
TASK_BOX = (np.array([0.40, -0.30, 0.60]), np.array([0.85, 0.30, 1.05]))  # goal positions, world (m)
CAP_PROTRUSION = 0.003  # m the cap still stands out of its housing when fully pressed
PRESSED_FRACTION = 0.95  # pressed: travel >= 95 % of the full travel
RELEASED_FRACTION = 0.20  # released: travel back below 20 % of the full travel after a press


MIN_TRAVEL, MAX_TRAVEL = 0.001, 0.02  # m
MAX_BUTTON_OFFSET = 0.1  # m: largest half-width of button_pos_range

# task part of the observation, after the shared part (impedance_gym.observations.OBS)
BUTTON_OBS = {
    "button_rel_pos": slice(39, 42),
    "button_rel_axis": slice(42, 45),
    "button_travel": 45,
    "pressed": 46,
}


class ButtonPressTask(Task):
    """Push a spring-loaded push button with a Baxter arm under fixed-stiffness impedance control.

    ## Description
    A 7-DOF Baxter arm (torque-controlled, peak torques 50/15 N m) stands in front of a desk with a
    push button (thesis §4.3.1, §5.2.1: 1 cm diameter, 5 mm travel, 200 N/m). Every physics step
    (1 ms) applies the task-space impedance law with K_P = 150, K_D = 22.5, M_d = 1 on all six axes
    (:mod:`impedance_gym.controller`). The policy never changes the stiffness (except in the
    ``variable_impedance`` comparison mode): it moves the desired pose x_d. The button's stiffness is
    hidden from the observation and reported in ``info["env_stiffness"]``.

    ## Action Space
    {action space}

    ## Observation Space
    ``Box(-inf, inf, (47,), float64)``, all measured (noisy if ``joint_noise_std``/``ft_noise_std``):

    | index | content | unit / frame |
    |---|---|---|
    {shared observation rows}
    | 39-41 | button cap top (at rest) relative to the hand | m, hand frame |
    | 42-44 | button axis (press direction) | unit vector, hand frame |
    | 45 | button travel so far | m |
    | 46 | pressed: 1 once the travel has reached 95 % this episode (``info["pressed"]``), else 0 | flag |

    ## Rewards
    ``dense`` (default): the shared potential-based form (``impedance_gym.env.InteractionEnv._dense_reward``),
    ``reward = (Phi_t - Phi_t-1) + 10 success - ctrl``, so the shaping telescopes over an episode and cannot
    be farmed (holding the button down earns nothing; pressing and letting go earns the bonus).
    ``Phi = reach + 2 press`` before the button has been pressed and ``Phi = 5 + 2 (1 - press)`` after,
    with ``reach = tolerance(|tip - cap top|, (0, 3 mm), margin 0.2 m)`` and ``press`` = travel / full
    travel; ``success`` = 1 on the success step; ``ctrl = 0.1 min(1, max(0, max_torque_ratio - 0.9))``, a
    bounded penalty for commanding beyond 90 % of a peak torque. ``info["reward_shaping"]``,
    ``info["reward_success"]``, ``info["reward_ctrl"]`` hold the terms and ``info["reward_potential"]`` Phi.
    ``sparse``: 1 on the success step, else 0.
    {safety costs}

    ## Success (``info["is_success"]``)
    ``info["pressed"]`` latches once the button's travel has reached 95 % of its full travel (checked
    every physics step). Success is the first step after that at which the travel is back below 20 %
    of the full travel (the hand has let the button go). The episode terminates on success.

    ## Starting State
    Arm at a ready posture (hand 0.17 m above the desk, pointing down) plus U(-0.02, 0.02) rad per joint,
    at rest; x_d = the hand's pose. Button stiffness and pose sampled from the kwargs.

    ## Episode End
    Terminated on success, or as a failure once the contact force exceeds ``max_force`` (50 N by default;
    ``info["force_limit_exceeded"]``, no success bonus); truncated after 300 steps (6 s at 50 Hz, the registered
    ``max_episode_steps``), or at once if the physics becomes unstable (NaN/Inf or a MuJoCo
    bad-qacc warning), then with ``info["unstable"] = True`` and the last finite observation.

    ## Arguments
    | kwarg | default | meaning |
    |---|---|---|
    | ``stiffness`` | 200.0 | button spring, N/m (> 0); a float or ``(low, high)`` sampled uniformly per reset |
    | ``damping`` | 0.5 | button damping, N s/m |
    | ``travel`` | 0.005 | full travel, m (0.001 <= travel <= 0.02) |
    | ``button_pos_range`` | (0.03, 0.03, 0.0) | half-widths (m, each <= 0.1) of the uniform offset of the button |
    | ``button_tilt_range`` | 0.0 | max tilt (rad, <= 0.5) of the button axis from vertical, uniform in [0, max] |
    | ``button_tilt`` | None | a fixed tilt (rad, <= 0.5), replacing the sampled one (heading still drawn per reset) |
    {common argument rows}

    ## Version History
    * v0: initial release. (Unversioned changes since: the reset ``info`` holds every key a step's has;
      ``stiffness`` must be > 0, ``travel`` >= 1 mm, ``button_pos_range`` <= 0.1 m; booleans and strings are
      refused as numbers.)
    * Unversioned: the optional safety costs ``force_penalty`` and ``torque_penalty`` (0 by default, so v0's
      rewards are unchanged; the PPO baselines train with them), and ``safety_cost`` ("step" by default;
      "peak" charges each cost once per episode, for its peak).
    """

    scene_file = "button_press.xml"
    task_box = TASK_BOX
    observation_size = 8
    tracked_joints = ("button_slide",)  # running max of the travel
    progress = ProgressMetric("button_travel", "button travel", "mm", 1e3, episode_key="button_max_travel")
    property_ranges = {"stiffness": (100.0, 800.0)}

    def __init__(
        self,
        stiffness: float | tuple[float, float] = 200.0,
        damping: float = 0.5,
        travel: float = 0.005,
        button_pos_range: tuple[float, float, float] = (0.03, 0.03, 0.0),
        button_tilt_range: float = 0.0,
        button_tilt: float | None = None,
    ) -> None:
        self.stiffness_range = check_range("stiffness", stiffness, positive=True)
        self.button_damping = check_nonnegative("damping", damping)
        self.travel = check_nonnegative("travel", travel, positive=True, upper=MAX_TRAVEL)
        if self.travel < MIN_TRAVEL:
            raise ValueError(f"travel must be in [{MIN_TRAVEL}, {MAX_TRAVEL}] m, got {travel!r}")
        self.button_pos_range = check_vector("button_pos_range", button_pos_range, 3, upper=MAX_BUTTON_OFFSET)
        self.button_tilt_range = check_nonnegative("button_tilt_range", button_tilt_range, upper=0.5)
        self.button_tilt = None if button_tilt is None else check_nonnegative("button_tilt", button_tilt, upper=0.5)
        self.spring = SpringJoint("button_slide", self.stiffness_range, self.button_damping, (0.0, self.travel))
        self._place_button(BUTTON_NOMINAL_POS.copy(), np.array([0.0, 0.0, -1.0]))

    def bind(self, sim) -> None:
        super().bind(sim)
        self.spring.bind(sim)
        self._base = self.body_id("button_base")
        self._cap = self.body_id("button")

    @property
    def env_stiffness(self) -> float:
        return self.spring.stiffness

    # -- geometry the policy may know -------------------------------------------------------------
    def _place_button(self, pos: np.ndarray, axis: np.ndarray) -> None:
        self.button_pos = pos
        self.button_axis = axis  # press direction, world
        # world position of the cap's top face centre with the button at rest
        self.button_top = pos - (self.travel + CAP_PROTRUSION) * axis

    @property
    def button_travel(self) -> float:
        return self.spring.position(self.sim.data)

    def pressing_rotation(self, ready_rotation: np.ndarray) -> np.ndarray:
        """The ready hand orientation, turned the least so that its z axis lies along the button axis."""
        return se3.aligned_rotation(ready_rotation, self.button_axis)

    # -- task hooks -------------------------------------------------------------------------------
    def initialize_episode(self, m: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
        self.spring.initialize(m, rng)
        m.body_pos[self._cap] = (0.0, 0.0, self.travel + CAP_PROTRUSION - 0.004)
        pos = BUTTON_NOMINAL_POS + rng.uniform(-1.0, 1.0, 3) * self.button_pos_range
        if self.button_tilt is not None:
            tilt = self.button_tilt
        else:
            tilt = rng.uniform(0.0, self.button_tilt_range) if self.button_tilt_range else 0.0
        heading = rng.uniform(0.0, 2.0 * np.pi)
        quat = se3.quat_from_axis_angle(np.array([np.cos(heading), np.sin(heading), 0.0]), tilt)
        m.body_pos[self._base] = pos
        m.body_quat[self._base] = quat
        self._place_button(pos, -se3.quat_to_matrix(quat)[:, 2])
        return {"env_stiffness": self.env_stiffness}

    @property
    def max_travel(self) -> float:
        """The largest travel seen at any physics step of the episode."""
        return self.tracked_max(0)

    @property
    def pressed(self) -> bool:
        return self.max_travel >= PRESSED_FRACTION * self.travel

    def progress_target(self) -> float:
        return self.travel

    def needed_force(self) -> float:
        """The spring force at the end of the travel, k * travel (N): all a press needs."""
        return self.env_stiffness * self.travel

    def figure_series(self, trace: dict[str, np.ndarray]) -> dict[str, Any]:
        """Hand and goal along the button axis: + away from the button, 0 the cap top at rest, -travel the end."""
        return {"axis_hand": -(trace["hand_pos"] - self.button_top) @ self.button_axis,
                "axis_goal": -(trace["goal_pos"] - self.button_top) @ self.button_axis,
                "axis_limit": np.float64(self.travel)}  # fmt: skip

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        obs = np.zeros(self.observation_size)
        obs[:3] = hand_rot.T @ (self.button_top - hand_pos)
        obs[3:6] = hand_rot.T @ self.button_axis
        obs[6] = self.button_travel
        obs[7] = float(self.pressed)  # the latch the reward and success depend on: keeps the MDP Markov
        return obs

    def potential(self) -> float:
        """Phi of the dense reward (see the class docstring): rises along approach, press and release."""
        press = min(max(self.button_travel / self.travel, 0.0), 1.0)
        if self.pressed:
            return 5.0 + 2.0 * (1.0 - press)
        return tolerance(math.dist(self.tip, self.button_top), (0.0, 0.003), 0.2) + 2.0 * press

    def evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        travel = self.button_travel
        success = self.pressed and travel <= RELEASED_FRACTION * self.travel

        info = {
            "is_success": bool(success),
            "pressed": bool(self.pressed),
            "env_stiffness": self.env_stiffness,
            "button_travel": travel,
            "button_max_travel": float(self.max_travel),
            "button_pos": self.button_pos.copy(),
            "button_axis": self.button_axis.copy(),
        }
        return {}, info


ButtonPressEnv = register_task(
    ButtonPressTask, env_id="ButtonPress-v0", max_episode_steps=300, policies="impedance_gym.policies.button",
    experiments=(Experiment("button", "ButtonPress-v0", "5.2.1", (200.0, 400.0), "N/m", "button_press_demo.png",
                            kwargs={"button_pos_range": (0.0, 0.0, 0.0)},
                            phases={2: "press starts", 3: "retract starts"}),),
)  # fmt: skip
