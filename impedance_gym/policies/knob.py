"""KnobTurn scripted policies: the thesis's stationary goal and moving goal (§4.3.2, §5.2.2).

They read only the observation (the knob's pose and axis, the measured arm state and wrench, the grasp
flag) and, for the torque-limit check, ``info["max_torque_ratio"]`` -- the robot's own commanded
torques. They never see the knob's stiffness, and they do not use the knob angle either (the turn is
judged from the hand's own rotation and the sensed moment).

Both start with the same phase 1 (thesis §4.3.2, phase one):
1. pre-grasp: x_d 5 cm in front of the knob on its axis, hand z along the axis (the hand's orientation
   turned the least); once the hand is there (3 mm) and slow (1 cm/s), x_d moves onto the grasp point
   (the knob's front on the axis); within 3 mm of it, at rest, the grasp command closes the hand, and
   phase 2 starts when the observation reports the knob grasped.

``moving-goal`` (thesis §4.3.2, §5.2.2 trial 2):
2. turn: guiding poses ``x_d(1), x_d(2), ...`` from ScLERP (:func:`impedance_gym.se3.sclerp_path`) between
   the grasp pose and that pose turned by 1.25 x the nominal 1.4 rad range about the knob axis through
   the knob centre (the policy does not know the exact end stop): one pose per 0.1 rad. The next pose
   becomes x_d when the hand has reached the current one (within half a pose step, 0.05 rad, and 3 mm)
   or has stalled short of it (after at least 3 steps on the pose, turning slower than 0.2 rad/s: the
   impedance alone does not turn the knob much further). The end of the range is sensed as a jump in
   the rotational stiffness the hand meets: when the next pose is due, the hand turned less than 25 %
   of the pose step since the previous pose was taken (a spring k lets it turn K/(K + k) of the step,
   > 80 % for k < 37 N m/rad) while exerting more than 0.5 N m about the axis. Then, or when the
   commanded torques come within 3 % of the peak torques (max_torque_ratio > 0.97: the arm cannot turn
   further), phase 3 starts. At the end stop a guiding pose 0.1 rad ahead asks ~15 N m of w2 (its peak),
   so there the torque check usually fires first: the "higher torque" of the thesis;
3. pull back: x_d 1 cm behind the hand along the axis, at the orientation of the guiding pose before the
   one it could not reach, grasp kept closed (the thesis pulls the knob back while holding its orientation).

In ``goal_absolute`` mode the scripts turn the commanded orientation by at most 0.05 rad per step (as
``goal_delta`` does): that mode would otherwise jump x_d up to 0.5 rad ahead of the hand (75 N m).

``stationary-goal`` (thesis §5.2.2, trial 1): after phase 1, x_d is placed once at the grasp pose turned
1.2 rad about the knob axis and left there (rate-limited by the action like every script).
"""

from __future__ import annotations

import math

import numpy as np

from impedance_gym import se3
from impedance_gym.policies.base import ArmObservation, ScriptedPolicy
from impedance_gym.tasks.knob import KNOB_OBS

NOMINAL_RANGE = 1.4  # rad: what a user "knows" of the knob's range (thesis: 1.4 rad)
STATIONARY_ANGLE = 1.2  # rad: thesis trial 1


def rotation_about_axis(centre: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """4x4 rigid motion: rotation by ``angle`` about the line through ``centre`` along the unit ``axis``."""
    rot = se3.so3_exp(np.asarray(axis, dtype=float) * angle)
    return se3.make_transform(rot, centre - rot @ centre)


def guiding_poses(grasp_pose: np.ndarray, centre: np.ndarray, axis: np.ndarray, angle: float, n: int) -> np.ndarray:
    """(n, 4, 4) ScLERP guiding poses from ``grasp_pose`` to it turned by ``angle`` about the knob axis.

    The relative motion is a pure rotation about the knob axis, so ScLERP's constant screw is that axis with
    zero pitch: the poses lie on the knob's arc, equally spaced by angle / (n - 1).
    """
    final = rotation_about_axis(centre, axis, angle) @ grasp_pose
    return se3.sclerp_path(grasp_pose, final, n)


class KnobObservation(ArmObservation):
    """World-frame quantities a policy needs, read from a KnobTurn observation."""

    def __init__(self, obs: np.ndarray) -> None:
        super().__init__(obs)
        self.grasp_point = self.point(obs[KNOB_OBS["grasp_rel_pos"]])
        self.centre = self.point(obs[KNOB_OBS["knob_rel_pos"]])
        self.axis = self.direction(obs[KNOB_OBS["knob_rel_axis"]])
        self.grasped = bool(obs[KNOB_OBS["grasped"]] > 0.5)

    def grasping_rotation(self) -> np.ndarray:
        """The hand's current orientation turned the least so that its z axis lies along the knob axis."""
        return self.aligned_rotation(self.axis)


class _KnobScript(ScriptedPolicy):
    """Phase 1, shared: pre-grasp, approach, grasp."""

    pregrasp_offset = 0.05  # m in front of the grasp point, on the axis
    near = 0.003  # m
    slow_speed = 0.01  # m/s

    def reset(self) -> None:
        super().reset()
        self.grasp_command = -1.0

    def _grasp_phase(self, ob: KnobObservation) -> np.ndarray | None:
        """Action of phase 1, or None once the knob is grasped (phase 2 starts)."""
        if self.phase == 0:
            self.rot = ob.grasping_rotation()
            self.pre_grasp = ob.grasp_point - self.pregrasp_offset * ob.axis
            self.approaching = False
            self.phase = 1
        if ob.grasped:
            return None
        speed = float(np.linalg.norm(ob.hand_vel))
        if not self.approaching:
            if np.linalg.norm(ob.hand_pos - self.pre_grasp) < self.near and speed < self.slow_speed:
                self.approaching = True
            else:
                return self.action_towards(ob, self.pre_grasp, self.rot)
        if np.linalg.norm(ob.hand_pos - ob.grasp_point) < self.near and speed < self.slow_speed:
            self.grasp_command = 1.0
        return self.action_towards(ob, ob.grasp_point, self.rot)


class StationaryGoalPolicy(_KnobScript):
    name = "stationary-goal"

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = KnobObservation(obs)
        if self.phase <= 1:
            action = self._grasp_phase(ob)
            if action is not None:
                return action
            self.target = rotation_about_axis(ob.centre, ob.axis, STATIONARY_ANGLE) @ ob.hand_pose()
            self.phase = 2
        return self.action_towards(ob, self.target[:3, 3], self.target[:3, :3])


class MovingGoalPolicy(_KnobScript):
    name = "moving-goal"
    overshoot = 1.25  # final guiding pose: this times the nominal range
    pose_step = 0.1  # rad between guiding poses
    reach_angle = 0.05  # rad: half a pose step
    reach_distance = 0.003  # m
    rest_speed = 0.2  # rad/s about the axis
    settle_steps = 1
    min_pose_steps = 3  # env steps on a guiding pose before the hand can count as at rest
    stall_ratio = 0.25  # turn / pose step below which the end stop is sensed
    contact_moment = 0.5  # N m
    torque_ratio_limit = 0.97
    pull_back = 0.01  # m

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = KnobObservation(obs)
        if self.phase <= 1:
            action = self._grasp_phase(ob)
            if action is not None:
                return action
            angle = self.overshoot * NOMINAL_RANGE
            n = int(math.ceil(angle / self.pose_step)) + 1
            self.grasp_rot = ob.hand_rot
            self.poses = guiding_poses(ob.hand_pose(), ob.centre, ob.axis, angle, n)
            self.step_angle = angle / (n - 1)
            self.index = 1
            self.rest_turn = 0.0  # hand turn when the last guiding pose was taken (the grasp: 0)
            self.slow_steps = 0
            self.pose_steps = 0
            self.phase = 2
        if self.phase == 2:
            turn = float(se3.so3_log(ob.hand_rot @ self.grasp_rot.T) @ ob.axis)  # hand turn about the axis
            target = self.poses[self.index]
            reached = (abs(self.index * self.step_angle - turn) < self.reach_angle
                       and np.linalg.norm(target[:3, 3] - ob.hand_pos) < self.reach_distance)
            self.pose_steps += 1
            slow = abs(float(ob.hand_angvel @ ob.axis)) < self.rest_speed and self.pose_steps > self.min_pose_steps
            self.slow_steps = self.slow_steps + 1 if slow else 0
            ratio = float(info.get("max_torque_ratio", 0.0)) if info else 0.0
            if reached or self.slow_steps >= self.settle_steps:
                moment = float(ob.moment @ ob.axis)
                end_stop = turn - self.rest_turn < self.stall_ratio * self.step_angle and moment > self.contact_moment
                if end_stop or ratio > self.torque_ratio_limit or self.index == len(self.poses) - 1:
                    self.phase = 3
                else:
                    self.rest_turn = turn
                    self.index += 1
                    self.slow_steps = 0
                    self.pose_steps = 0
            elif ratio > self.torque_ratio_limit:
                self.phase = 3
            if self.phase == 2:
                target = self.poses[self.index]
                return self.action_towards(ob, target[:3, 3], target[:3, :3])
            self.hold_rot = self.poses[max(self.index - 1, 0)][:3, :3]
            self.hold_pos = ob.hand_pos - self.pull_back * ob.axis
        return self.action_towards(ob, self.hold_pos, self.hold_rot)


POLICIES = {"moving-goal": MovingGoalPolicy, "stationary-goal": StationaryGoalPolicy}
