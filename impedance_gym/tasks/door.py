"""DoorOpen-v0: grasp the knob of a spring-loaded door and pull the door open to a target angle."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from impedance_gym import se3
from impedance_gym.registration import register_task
from impedance_gym.rewards import tolerance
from impedance_gym.tasks.base import Experiment, GraspSpec, ProgressMetric, SpringJoint, Task
from impedance_gym.validation import check_choice, check_nonnegative, check_range, check_vector

# nominal door pose (the hinge frame, body "door" in assets/door_open.xml): on the hinge axis at knob height
DOOR_NOMINAL_POS = np.array([0.155, 0.445, 0.9])
DOOR_NOMINAL_YAW = -math.pi / 4  # rad about world z: the door faces the robot diagonally
KNOB_RADIUS = 0.7  # m from the hinge axis to the grasp site (thesis §5.2.3)
HINGE_RANGE = (0.0, 1.2)  # rad: the door swings 0 (closed) ... 1.2 (stop)
TASK_BOX = (np.array([0.25, -0.40, 0.65]), np.array([0.90, 0.30, 1.15]))  # goal positions, world (m)

# task part of the observation, after the shared part (impedance_gym.observations.OBS)
DOOR_OBS = {
    "knob_rel_pos": slice(39, 42),
    "knob_rel_axis": slice(42, 45),
    "hinge_rel_pos": slice(45, 48),
    "hinge_rel_axis": slice(48, 51),
    "door_angle": 51,
    "target_angle": 52,
    "grasped": 53,
}


ARC_REFERENCES = ("arc", "grasp")


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class DoorOpenTask(Task):
    """Pull a spring-loaded door open with a Baxter arm under fixed-stiffness impedance control.

    ## Description
    A 7-DOF Baxter arm (torque-controlled, peak torques 50/15 N m) faces an interior door hinged about a
    vertical axis, with a torsional spring (a door closer) at the hinge (thesis §4.3.3, §5.2.3: the knob
    0.70 m from the hinge, 10 N m/rad, opened to 30 degrees). The door opens TOWARD the robot: the hand grasps
    the knob approaching it horizontally (hand z axis into the door) and pulls it along the knob's circular
    arc. Every physics step (1 ms) applies the task-space impedance law with K_P = 150, K_D = 22.5, M_d = 1 on
    all six axes (:mod:`impedance_gym.controller`); the policy moves the desired pose x_d and commands the
    idealised grasp (a weld between the hand and the door that engages at the current relative pose when
    the probe tip is within 1 cm of the knob's grasp site and the hand z axis within 0.25 rad of the site's z
    axis, see :class:`impedance_gym.simulation.WeldGrasp`). The hinge stiffness and friction are hidden from the
    observation and reported in ``info["env_stiffness"]`` and ``info["env_friction"]``.

    Nominal geometry (world, m): hinge axis the vertical line through (0.155, 0.445), knob grasp site at
    (0.65, -0.05, 0.90), door normal (into the door) (0.707, 0.707, 0). Over 30 degrees the knob travels
    0.36 m toward the robot, to (0.34, -0.23, 0.90), and the hand yaws by 30 degrees with the door.

    ## Action Space
    {action space}

    ## Observation Space
    ``Box(-inf, inf, (54,), float64)``, all measured (noisy if ``joint_noise_std``/``ft_noise_std``):

    | index | content | unit / frame |
    |---|---|---|
    {shared observation rows}
    | 39-41 | knob grasp site (current) relative to the hand | m, hand frame |
    | 42-44 | knob approach axis (grasp site z axis, into the door) | unit vector, hand frame |
    | 45-47 | hinge axis point (on the axis, at the knob's closed height) relative to the hand | m, hand frame |
    | 48-50 | hinge axis direction (a positive rotation about it opens the door) | unit vector, hand frame |
    | 51 | door angle (0 = closed) | rad |
    | 52 | target angle (``target_angle``) | rad |
    | 53 | grasped flag (1 = the weld is engaged) | - |

    ## Rewards
    ``dense`` (default): the shared potential-based form (``impedance_gym.env.InteractionEnv._dense_reward``),
    ``reward = (Phi_t - Phi_t-1) + 10 success - ctrl - arc`` with ``Phi = reach`` before the grasp
    (``tolerance(|tip - knob|, (0, 5 mm), margin 0.2 m)``) and ``Phi = 2 + 2 open`` while grasped
    (``open`` = door angle / target angle, clipped to [0, 1]); ``ctrl = 0.1 min(1, max(0, max_torque_ratio -
    0.9))`` and the per-step cost ``arc = min(1, arc_deviation / 0.05 m)`` while grasped (with
    ``arc_reference="grasp"``: ``min(1, |arc_deviation - its value when the grasp engaged| / 0.05 m)``). The
    terms are in ``info["reward_<term>"]`` (shaping, success, ctrl, arc, potential). ``sparse``: 1 on the success step,
    else 0.
    {safety costs}

    ## Success (``info["is_success"]``)
    At the target and held, within the torque limits (thesis §5.2.3): the door angle is at least
    ``target_angle`` while the hand holds the knob (``info["grasped"]``), with no joint torque saturated
    (``info["torque_saturated"]``: no commanded torque beyond its peak at any physics step of the env step),
    at every env step (50 Hz) for ``hold_time`` s (default 0.5 s) without a break; a step that breaks any
    of the three starts the hold again. Success is the env step at which the hold has lasted ``hold_time``
    (``info["hold_elapsed"]``: s of the current hold, 0 outside one). ``hold_time=0`` is the v0 rule, a
    single crossing: success at the first env step with the door at the target while grasped, torques
    unchecked (a door that overshoots past the target and falls back, or gets there only with saturated
    torques, passes it). The episode terminates on success. ``info`` also reports ``door_angle`` (rad), ``hinge_torque``
    (N m: the hinge spring plus damper torque, positive when it resists opening; static: ``k * angle``),
    ``arc_deviation`` (m: distance of the probe tip from the ideal knob arc, the circle of radius 0.70 m
    about the hinge axis at knob height) and ``arc_deviation_max`` (its maximum over the env steps while
    grasped), ``env_stiffness``, ``env_friction`` and the door geometry (``hinge_pos``, ``hinge_axis``, ``knob_pos``).

    ## Starting State
    Arm at a ready posture (hand 0.61 m in front of the mount, 0.87 m high, pointing down) plus
    U(-0.02, 0.02) rad per joint, at rest; x_d = the hand's pose; door closed (angle 0), hand open.
    Hinge stiffness and door pose sampled from the kwargs.

    ## Episode End
    Terminated on success, or as a failure once the contact force exceeds ``max_force`` (50 N by default;
    ``info["force_limit_exceeded"]``, no success bonus); truncated after 500 steps (10 s at 50 Hz, the
    registered ``max_episode_steps``),
    or at once if the physics becomes unstable (NaN/Inf or a MuJoCo bad-qacc warning), then with
    ``info["unstable"] = True`` and the last finite observation.

    ## Arguments
    | kwarg | default | meaning |
    |---|---|---|
    | ``stiffness`` | 10.0 | hinge spring, N m/rad (> 0); a float or ``(low, high)`` sampled uniformly per reset |
    | ``hinge_damping`` | 0.5 | hinge damping, N m s/rad |
    | ``friction`` | 0.0 | hinge friction loss, N m (>= 0); a float or ``(low, high)`` sampled uniformly per reset |
    | ``target_angle`` | 0.5236 | success angle, rad (30 degrees; 0 < target <= 1.0) |
    | ``door_pos_range`` | (0.02, 0.02, 0.0) | half-widths (m) of the uniform offset of the hinge |
    | ``door_yaw_range`` | 0.0 | max yaw (rad, <= 0.2) of the door about its hinge axis, uniform |
    | ``hold_time`` | 0.5 | s at the target, grasped, unsaturated, for success (0: the v0 single crossing) |
    | ``arc_reference`` | "arc" | the ``arc`` cost's measure: "arc" (v0) or "grasp" (Rewards, Version History) |
    {common argument rows}

    ## Version History
    * v0: initial release. (Unversioned changes since: the reset ``info`` holds every key a step's has;
      ``stiffness`` must be > 0; booleans and strings are refused as numbers. Success now means at the target
      and held for ``hold_time`` = 0.5 s within the torque limits; before, one env step at the target while
      grasped was enough, and ``hold_time=0`` restores that rule: with a truly stationary goal the door
      overshoots the target and settles short of it, which the old rule counted as a success.)
    * Unversioned: the optional safety costs ``force_penalty`` and ``torque_penalty`` (0 by default, so v0's
      rewards are unchanged; the PPO baselines train with them), and ``safety_cost`` ("step" by default;
      "peak" charges each cost once per episode, for its peak).
    * Unversioned: ``friction`` may be a ``(low, high)`` range sampled per reset (after the stiffness; a fixed
      value draws nothing, so seeded episodes at the defaults are unchanged); ``info["env_friction"]``.
    * Unversioned: ``arc_reference`` ("arc" by default: v0's rewards unchanged). The weld holds the hand at the
      pose where the grasp engaged, anywhere within 1 cm of the knob's grasp site, so the tip's distance from
      the ideal arc is, within 0.3 mm, that grasp offset for the whole opening: the default ``arc`` cost charges
      an imprecise (but accepted) grasp 0.13-0.2 per grasped step, 35-49 over an opening, more than the success
      bonus and the shaping together (13), so that a success is worth less than never grasping (the collapse
      of the PPO baselines, baselines/README.md). "grasp" charges only the deviation's change after the grasp:
      the hand dragged off the arc, which is what the cost is for.
    """

    scene_file = "door_open.xml"
    task_box = TASK_BOX
    observation_size = 15
    grasp = GraspSpec("door_knob", "knob")
    tracked_joints = ("door_hinge",)  # running max of the door angle
    progress = ProgressMetric("door_angle", "door angle", "deg", math.degrees(1.0), angle=True)
    property_ranges = {"stiffness": (5.0, 15.0)}
    track_abs_max = ("hinge_torque",)

    def __init__(
        self,
        stiffness: float | tuple[float, float] = 10.0,
        hinge_damping: float = 0.5,
        friction: float | tuple[float, float] = 0.0,
        target_angle: float = math.radians(30.0),
        door_pos_range: tuple[float, float, float] = (0.02, 0.02, 0.0),
        door_yaw_range: float = 0.0,
        hold_time: float = 0.5,
        arc_reference: str = "arc",
    ) -> None:
        self.stiffness_range = check_range("stiffness", stiffness, positive=True)
        self.hinge_damping = check_nonnegative("hinge_damping", hinge_damping)
        self.friction_range = check_range("friction", friction)
        self.target_angle = check_nonnegative("target_angle", target_angle, positive=True, upper=1.0)
        self.door_pos_range = check_vector("door_pos_range", door_pos_range, 3, upper=0.1)
        self.door_yaw_range = check_nonnegative("door_yaw_range", door_yaw_range, upper=0.2)
        self.hold_time = check_nonnegative("hold_time", hold_time, upper=10.0)
        self.arc_reference = check_choice("arc_reference", arc_reference, ARC_REFERENCES)
        self._arc_at_grasp: float | None = None  # arc_deviation when the current grasp engaged
        self.spring = SpringJoint("door_hinge", self.stiffness_range, self.hinge_damping, HINGE_RANGE,
                                  frictionloss=self.friction_range, spring_ref=0.0)  # fmt: skip
        self.arc_deviation_max = 0.0
        self._hold_start: float | None = None  # simulated time (s) the current hold began, None outside one

    def bind(self, sim) -> None:
        super().bind(sim)
        self.spring.bind(sim)
        m = sim.model
        self._door = self.body_id("door")
        self._frame = self.body_id("door_frame")
        self._knob = self.site_id("knob")
        self._knob_local = m.body_pos[self.body_id("door_knob")].copy()
        self._place_door(DOOR_NOMINAL_POS.copy(), DOOR_NOMINAL_YAW)

    @property
    def env_stiffness(self) -> float:
        return self.spring.stiffness

    @property
    def env_friction(self) -> float:
        """The hinge friction loss (N m) of this episode."""
        return self.spring.frictionloss

    # -- geometry the policy may know -------------------------------------------------------------
    def _place_door(self, pos: np.ndarray, yaw: float) -> None:
        self.hinge_pos = pos  # on the hinge axis, at knob height
        self.hinge_axis = np.array([0.0, 0.0, -1.0])  # world: the joint axis (local -z, the door stays upright)
        self.door_rotation = se3.quat_to_matrix(_yaw_quat(yaw))  # closed door frame, world
        self.knob_closed = pos + self.door_rotation @ self._knob_local
        self.knob_radius = float(np.linalg.norm(self._knob_local[:2]))

    @property
    def door_angle(self) -> float:
        return self.spring.position(self.sim.data)

    @property
    def max_door_angle(self) -> float:
        """The largest door angle seen at any physics step of the episode."""
        return self.tracked_max(0)

    @property
    def hinge_torque(self) -> float:
        """Spring + damper torque of the hinge, N m, positive when it resists opening."""
        return self.spring.passive_torque(self.sim.data)

    @property
    def knob_pos(self) -> np.ndarray:
        return self.sim.data.site_xpos[self._knob].copy()

    def knob_pose(self, angle: float | None = None) -> np.ndarray:
        """The knob grasp frame (4x4, world) at door ``angle`` (default: the current angle)."""
        a = self.door_angle if angle is None else float(angle)
        r_open = se3.so3_exp(self.hinge_axis * a)
        rot = r_open @ self.door_rotation @ se3.quat_to_matrix(self.sim.model.site_quat[self._knob])
        return se3.make_transform(rot, self.hinge_pos + r_open @ (self.knob_closed - self.hinge_pos))

    def arc_deviation_of(self, point: np.ndarray) -> float:
        """Distance (m) of ``point`` from the ideal knob arc: the circle of the knob about the hinge axis."""
        v = np.asarray(point, dtype=float) - self.hinge_pos
        along = float(v @ self.hinge_axis)
        radial = float(np.linalg.norm(v - along * self.hinge_axis))
        return math.hypot(radial - self.knob_radius, along)

    @property
    def arc_deviation(self) -> float:
        return self.arc_deviation_of(self.tip)

    def progress_target(self) -> float:
        return self.target_angle

    # -- task hooks -------------------------------------------------------------------------------
    def initialize_episode(self, m: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
        self.spring.initialize(m, rng)
        pos = DOOR_NOMINAL_POS + rng.uniform(-1.0, 1.0, 3) * self.door_pos_range
        yaw = DOOR_NOMINAL_YAW + (rng.uniform(-1.0, 1.0) * self.door_yaw_range if self.door_yaw_range else 0.0)
        for body in (self._door, self._frame):
            m.body_pos[body] = pos
            m.body_quat[body] = _yaw_quat(yaw)
        self._place_door(pos, yaw)
        self.arc_deviation_max = 0.0
        self._hold_start = None
        self._arc_at_grasp = None
        return {"env_stiffness": self.env_stiffness, "env_friction": self.env_friction, **self._geometry_info()}

    def _geometry_info(self) -> dict[str, Any]:
        return {"hinge_pos": self.hinge_pos.copy(), "hinge_axis": self.hinge_axis.copy(),
                "knob_pos": self.knob_pos, "target_angle": self.target_angle}

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        obs = np.zeros(self.observation_size)
        d = self.sim.data
        knob = d.site_xpos[self._knob]
        obs[0:3] = hand_rot.T @ (knob - hand_pos)
        obs[3:6] = hand_rot.T @ d.site_xmat[self._knob][2::3]
        obs[6:9] = hand_rot.T @ (self.hinge_pos - hand_pos)
        obs[9:12] = hand_rot.T @ self.hinge_axis
        obs[12] = self.door_angle
        obs[13] = self.target_angle
        obs[14] = float(self.grasped)
        return obs

    def potential(self) -> float:
        """Phi = reach before the grasp; 2 + 2 open while grasped (open = angle / target angle)."""
        if self.grasped:
            return 2.0 + 2.0 * min(max(self.door_angle / self.target_angle, 0.0), 1.0)
        return tolerance(math.dist(self.tip, self.sim.data.site_xpos[self._knob]), (0.0, 0.005), 0.2)

    def evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        angle = self.door_angle
        at_target = self.grasped and angle >= self.target_angle
        if self.hold_time == 0.0:  # v0: a single crossing, torques unchecked
            success, elapsed = at_target, 0.0
        else:
            now = float(self.sim.data.time)
            if at_target and not self.sim.step_saturated:
                if self._hold_start is None:
                    self._hold_start = now
                elapsed = now - self._hold_start
            else:
                self._hold_start, elapsed = None, 0.0
            success = elapsed >= self.hold_time - 1e-9
        deviation = self.arc_deviation
        if self.grasped:
            self.arc_deviation_max = max(self.arc_deviation_max, deviation)
            if self._arc_at_grasp is None:
                self._arc_at_grasp = deviation
        else:
            self._arc_at_grasp = None
        charged = abs(deviation - self._arc_at_grasp) if (self.grasped and self.arc_reference == "grasp") else deviation
        penalties = {"arc": float(self.grasped) * min(1.0, charged / 0.05)}
        info = {
            "is_success": bool(success),
            "env_stiffness": self.env_stiffness,
            "env_friction": self.env_friction,
            "door_angle": angle,
            "door_max_angle": self.max_door_angle,
            "hold_elapsed": elapsed,
            "hinge_torque": self.hinge_torque,
            "arc_deviation": deviation,
            "arc_deviation_max": self.arc_deviation_max,
            **self._geometry_info(),
        }
        return penalties, info


DoorOpenEnv = register_task(
    DoorOpenTask, env_id="DoorOpen-v0", max_episode_steps=500, policies="impedance_gym.policies.door",
    experiments=(Experiment("door", "DoorOpen-v0", "5.2.3", (10.0,), "N m/rad", "door_open_demo.png",
                            kwargs={"door_pos_range": (0.0, 0.0, 0.0)},
                            phases={2: "grasp approach", 3: "opening starts (grasped)"}),),
)  # fmt: skip
