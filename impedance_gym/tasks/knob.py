"""KnobTurn-v0: grasp a spring-loaded spherical door knob and turn it to the end of its range."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from impedance_gym import se3
from impedance_gym.registration import register_task
from impedance_gym.rewards import tolerance
from impedance_gym.tasks.base import (
    Experiment,
    GraspSpec,
    ProgressMetric,
    SpringJoint,
    Task,
    moment_about_axis,
)
from impedance_gym.validation import check_nonnegative, check_range, check_vector

KNOB_NOMINAL_POS = np.array([0.60, 0.25, 0.90])  # world position of the knob centre
KNOB_NOMINAL_AXIS = np.array([0.0, 1.0, 0.0])  # knob axis, into the panel (thesis: parallel to world y)
KNOB_RADIUS = 0.025  # m: the grasp point is the knob's front on the axis, this far from the centre
TASK_BOX = (np.array([0.35, -0.10, 0.65]), np.array([0.85, 0.40, 1.10]))  # goal positions, world (m)
TURNED_FRACTION = 0.95  # success: knob angle >= 95 % of its range while grasped
MAX_KNOB_YAW = 0.5  # rad: largest allowed knob_yaw_range
MAX_KNOB_ANGLE = 2.5  # rad: largest allowed max_angle

# task part of the observation, after the shared part (impedance_gym.observations.OBS)
KNOB_OBS = {
    "grasp_rel_pos": slice(39, 42),
    "knob_rel_pos": slice(42, 45),
    "knob_rel_axis": slice(45, 48),
    "knob_angle": 48,
    "grasped": 49,
}


def _base_quat(axis_yaw: float) -> np.ndarray:
    """knob_base orientation: its z axis turned onto world +y, then the whole frame yawed about world z."""
    tilt = se3.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), -0.5 * math.pi)
    return se3.quat_mul(se3.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), axis_yaw), tilt)


class KnobTurnTask(Task):
    """Grasp and turn a spring-loaded spherical door knob with a Baxter arm under fixed-stiffness impedance control.

    ## Description
    A 7-DOF Baxter arm (torque-controlled, peak torques 50/15 N m) stands next to a vertical panel with a
    spherical door knob (thesis §4.3.2, §5.2.2: 5 cm diameter, rotation range 1.4 rad, torsional spring
    10 N m/rad, knob axis parallel to world y). Every physics step (1 ms) applies the task-space impedance
    law with K_P = 150, K_D = 22.5, M_d = 1 on all six axes (:mod:`impedance_gym.controller`); with the
    quaternion orientation error the rotational stiffness is 150 N m/rad for small angles. The policy
    never changes the stiffness (except in the ``variable_impedance`` comparison mode): it moves the
    desired pose x_d and commands the grasp. The knob's stiffness is hidden from the observation and
    reported in ``info["env_stiffness"]``.

    The knob centre is at (0.60, 0.25, 0.90) m (world) plus the ``knob_pos_range`` offset; its axis points
    into the panel (world +y, yawed about world z by up to ``knob_yaw_range``); the knob turns about the
    axis in the right-hand sense, from 0 (spring at rest) to its end stop at ``max_angle``. Turning it is
    wrist roll: with the hand's z axis along the knob axis (the w2 axis) and the probe tip on it, the
    spring torque k theta loads joint w2 (15 N m peak) one to one, so success needs
    k * 0.95 * max_angle < 15 N m: k < 11.3 N m/rad at the default 1.4 rad range. A stiffer knob cannot be
    turned to success by this arm (the ``moving-goal`` script succeeds up to 10.5 N m/rad, where it keeps
    3 % torque margin).

    Grasping is idealised (shared with the other grasping tasks, see ``impedance_gym.simulation.WeldGrasp``): the
    scene holds an inactive weld equality ``grasp`` between the hand and the knob's grip body
    ``knob_grip``. With the grasp command (the last action element) > 0 the weld engages, at the current
    relative pose, as soon as the probe tip (site ``ee``) is within 1 cm of the grasp site ``knob_grasp``
    (the knob's front point on its axis) and the hand's z axis within 0.25 rad of the knob axis (the
    site's z axis); with the command <= 0 it releases. There are no contacts: the knob is only moved
    through the weld. ``info["grasped"]`` (and observation element 49) tells whether the weld is on.

    The grasp is compliant in translation: ``knob_grip`` (20 g, gravity-compensated) sits on the knob on
    three slide springs of 3,000 N/m (the gripper pads' give), rotation is transmitted rigidly. A weld
    that is rigid in translation makes the closed loop unstable: with the hand held, the force feedback of
    the impedance law (``J^T h_e`` and ``-M_d^-1 h_e``) iterates the constraint force with the factor
    ``I - Lambda M_d^-1`` per physics step, and the arm's translational operational-space inertia Lambda
    (3.4 - 10.9 kg at the grasp pose) exceeds 2 M_d = 2 kg. The rotational Lambda (< 0.7 kg m^2) is
    below 2 M_d, so the knob hinge and its end stop can stay rigid.

    ## Action Space
    {action space}

    ## Observation Space
    ``Box(-inf, inf, (50,), float64)``, all measured (noisy if ``joint_noise_std``/``ft_noise_std``); the
    knob's pose is what a robot knows of the scene (e.g. from vision), its angle what it sees of the knob:

    | index | content | unit / frame |
    |---|---|---|
    {shared observation rows}
    | 39-41 | grasp point (knob front on the axis) relative to the hand | m, hand frame |
    | 42-44 | knob centre relative to the hand | m, hand frame |
    | 45-47 | knob axis (into the panel; positive turns are right-handed about it) | unit vector, hand frame |
    | 48 | knob angle | rad |
    | 49 | grasped (weld on) | 0 or 1 |

    ## Rewards
    ``dense`` (default): the shared potential-based form (``impedance_gym.env.InteractionEnv._dense_reward``),
    ``reward = (Phi_t - Phi_t-1) + 10 success - ctrl`` with ``Phi = reach`` before the grasp
    (``tolerance(|tip - grasp point|, (0, 5 mm), margin 0.2 m)``) and ``Phi = 2 + 4 turn`` while grasped
    (``turn`` = knob angle / range); ``ctrl = 0.1 min(1, max(0, max_torque_ratio - 0.9))``. The terms are in
    ``info["reward_shaping"]``, ``["reward_success"]``, ``["reward_ctrl"]``, ``["reward_potential"]``.
    ``sparse``: 1 on the success step, else 0.
    {safety costs}

    ## Success (``info["is_success"]``)
    The knob angle is at least 95 % of its range (``turned_fraction``) while the knob is grasped, at the end of
    an env step.
    The episode terminates on success. ``info`` also reports ``knob_angle`` and ``knob_max_angle`` (rad,
    the latter over every physics step) and ``knob_axis_moment`` (N m): the measured wrench's moment about the
    knob axis through the knob centre, positive in the turning sense (k theta when the knob is held still).

    ## Starting State
    Arm at a ready posture (hand 0.61 m in front of the mount, 0.87 m high, pointing down) plus
    U(-0.02, 0.02) rad per joint, at rest; x_d = the hand's pose; knob at 0 rad, not grasped. Knob
    stiffness and pose sampled from the kwargs.

    ## Episode End
    Terminated on success, or as a failure once the contact force exceeds ``max_force`` (50 N by default;
    ``info["force_limit_exceeded"]``, no success bonus); truncated after 400 steps (8 s at 50 Hz, the
    registered ``max_episode_steps``),
    or at once if the physics becomes unstable (NaN/Inf or a MuJoCo bad-qacc warning), then with
    ``info["unstable"] = True`` and the last finite observation.

    ## Arguments
    | kwarg | default | meaning |
    |---|---|---|
    | ``stiffness`` | 10.0 | torsional spring, N m/rad (> 0); a float or ``(low, high)`` sampled uniformly per reset |
    | ``damping`` | 0.05 | knob damping, N m s/rad |
    | ``max_angle`` | 1.4 | rotation range (end stop), rad (0 < max_angle <= 2.5) |
    | ``knob_pos_range`` | (0.03, 0.02, 0.03) | half-widths (m) of the uniform offset of the knob centre |
    | ``knob_yaw_range`` | 0.0 | max yaw (rad, <= 0.5) of the knob axis about world z, uniform +- |
    | ``turned_fraction`` | 0.95 | success: angle >= this times ``max_angle`` (0 < f <= 2; 1: the stop; > 1: never) |
    {common argument rows}

    ## Version History
    * v0: initial release. (Unversioned changes since: the reset ``info`` holds every key a step's has;
      ``stiffness`` must be > 0; booleans and strings are refused as numbers.)
    * Unversioned: the optional safety costs ``force_penalty`` and ``torque_penalty`` (0 by default, so v0's
      rewards are unchanged; the PPO baselines train with them), and ``safety_cost`` ("step" by default;
      "peak" charges each cost once per episode, for its peak).
    """

    scene_file = "knob_turn.xml"
    task_box = TASK_BOX
    observation_size = 11
    grasp = GraspSpec("knob_grip", "knob_grasp")
    tracked_joints = ("knob_hinge",)  # running max of the knob angle
    progress = ProgressMetric("knob_angle", "knob angle", "deg", math.degrees(1.0), angle=True)
    property_ranges = {"stiffness": (5.0, 15.0)}
    track_abs_max = ("knob_axis_moment",)  # the sweep records the episode's peak moment about the knob axis
    video_camera = "knob_closeup"  # the knob and the gripper from the side: the overview shows the knob too small

    def __init__(
        self,
        stiffness: float | tuple[float, float] = 10.0,
        damping: float = 0.05,
        max_angle: float = 1.4,
        knob_pos_range: tuple[float, float, float] = (0.03, 0.02, 0.03),
        knob_yaw_range: float = 0.0,
        turned_fraction: float | None = None,
    ) -> None:
        self.stiffness_range = check_range("stiffness", stiffness, positive=True)
        self.knob_damping = check_nonnegative("damping", damping)
        self.max_angle = check_nonnegative("max_angle", max_angle, positive=True, upper=MAX_KNOB_ANGLE)
        self.knob_pos_range = check_vector("knob_pos_range", knob_pos_range, 3, upper=0.1)
        self.knob_yaw_range = check_nonnegative("knob_yaw_range", knob_yaw_range, upper=MAX_KNOB_YAW)
        fraction = TURNED_FRACTION if turned_fraction is None else turned_fraction  # read at make time
        self.turned_fraction = check_nonnegative("turned_fraction", fraction, positive=True, upper=2.0)
        self.spring = SpringJoint("knob_hinge", self.stiffness_range, self.knob_damping, (0.0, self.max_angle))
        self._place_knob(KNOB_NOMINAL_POS.copy(), KNOB_NOMINAL_AXIS.copy())

    def bind(self, sim) -> None:
        super().bind(sim)
        self.spring.bind(sim)
        self._base = self.body_id("knob_base")

    @property
    def env_stiffness(self) -> float:
        return self.spring.stiffness

    # -- geometry the policy may know -------------------------------------------------------------
    def _place_knob(self, centre: np.ndarray, axis: np.ndarray) -> None:
        self.knob_centre = centre
        self.knob_axis = axis  # into the panel, world
        self.grasp_point = centre - KNOB_RADIUS * axis  # the knob's front on the axis (site knob_grasp)

    @property
    def knob_angle(self) -> float:
        return self.spring.position(self.sim.data)

    @property
    def max_knob_angle(self) -> float:
        """The largest knob angle seen at any physics step of the episode."""
        return self.tracked_max(0)

    @property
    def knob_axis_moment(self) -> float:
        """The measured wrench's moment about the knob axis (the line through the knob centre), N m.

        ``sim.measured_wrench`` is what the hand exerts on the knob (force, then moment about the probe tip,
        world frame, noisy with ``ft_noise_std``); referred to the centre c it is ``m_tip + (tip - c) x f``,
        and its component along the axis is what turns the knob: k theta when held still against the spring.
        """
        return moment_about_axis(self.sim.measured_wrench, self.tip, self.knob_centre, self.knob_axis)

    def grasping_rotation(self, ready_rotation: np.ndarray) -> np.ndarray:
        """The ready hand orientation, turned the least so that its z axis lies along the knob axis."""
        return se3.aligned_rotation(ready_rotation, self.knob_axis)

    def progress_target(self) -> float:
        return self.turned_fraction * self.max_angle

    # -- task hooks -------------------------------------------------------------------------------
    def initialize_episode(self, m: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
        self.spring.initialize(m, rng)
        centre = KNOB_NOMINAL_POS + rng.uniform(-1.0, 1.0, 3) * self.knob_pos_range
        yaw = float(rng.uniform(-self.knob_yaw_range, self.knob_yaw_range)) if self.knob_yaw_range else 0.0
        quat = _base_quat(yaw)
        m.body_pos[self._base] = centre
        m.body_quat[self._base] = quat
        self._place_knob(centre, se3.quat_to_matrix(quat)[:, 2])
        return {"env_stiffness": self.env_stiffness}

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        obs = np.zeros(self.observation_size)
        obs[0:3] = hand_rot.T @ (self.grasp_point - hand_pos)
        obs[3:6] = hand_rot.T @ (self.knob_centre - hand_pos)
        obs[6:9] = hand_rot.T @ self.knob_axis
        obs[9] = self.knob_angle
        obs[10] = float(self.grasped)
        return obs

    def potential(self) -> float:
        """Phi = reach + grasped + 4 turn (turn = angle / range while grasped)."""
        if self.grasped:
            return 2.0 + 4.0 * min(max(self.knob_angle / self.max_angle, 0.0), 1.0)
        return tolerance(math.dist(self.tip, self.grasp_point), (0.0, 0.005), 0.2)

    def evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        angle = self.knob_angle
        success = self.grasped and angle >= self.turned_fraction * self.max_angle
        info = {
            "is_success": bool(success),
            "env_stiffness": self.env_stiffness,
            "knob_angle": angle,
            "knob_max_angle": self.max_knob_angle,
            "knob_axis_moment": self.knob_axis_moment,
            "knob_centre": self.knob_centre.copy(),
            "knob_axis": self.knob_axis.copy(),
        }
        return {}, info


KnobTurnEnv = register_task(
    KnobTurnTask, env_id="KnobTurn-v0", max_episode_steps=400, policies="impedance_gym.policies.knob",
    experiments=(Experiment("knob", "KnobTurn-v0", "5.2.2", (10.0,), "N m/rad", "knob_turn_demo.png",
                            kwargs={"knob_pos_range": (0.0, 0.0, 0.0)},
                            phases={2: "turn starts (grasped)", 3: "pull back starts"}),),
)  # fmt: skip
