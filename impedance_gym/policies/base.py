"""What every scripted policy shares: reading the observation, noticing a new episode, and turning a
target goal pose into an action (through the env's :class:`impedance_gym.actions.ActionMap`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from impedance_gym import se3
from impedance_gym.actions import MAX_GOAL_ROTATION_STEP, ActionMap
from impedance_gym.observations import OBS


class ArmObservation:
    """World-frame arm quantities read from the shared part of an observation (``impedance_gym.observations.OBS``).

    Tasks' observation readers subclass it and add their part (positions given relative to the hand, in
    the hand frame, come back to the world frame with :meth:`point` and :meth:`direction`).
    """

    def __init__(self, obs: np.ndarray) -> None:
        self.hand_pos = obs[OBS["hand_pos"]]
        self.hand_rot = se3.quat_to_matrix(obs[OBS["hand_quat"]])
        self.hand_vel = obs[OBS["hand_linvel"]]
        self.hand_angvel = obs[OBS["hand_angvel"]]
        self.goal_pos = self.point(obs[OBS["goal_rel_pos"]])
        self.goal_rot = self.hand_rot @ se3.so3_exp(obs[OBS["goal_rel_rot"]])
        self.wrench = obs[OBS["wrench"]]
        self.force = self.wrench[:3]
        self.moment = self.wrench[3:]

    def point(self, relative: np.ndarray) -> np.ndarray:
        """World position of a point given relative to the hand in the hand frame."""
        return self.hand_pos + self.hand_rot @ relative

    def direction(self, relative: np.ndarray) -> np.ndarray:
        """World unit vector of a direction given in the hand frame."""
        d = self.hand_rot @ relative
        return d / np.linalg.norm(d)

    def hand_pose(self) -> np.ndarray:
        return se3.make_transform(self.hand_rot, self.hand_pos)

    def aligned_rotation(self, axis: np.ndarray) -> np.ndarray:
        """The hand's current orientation turned the least so that its z axis lies along ``axis``."""
        return se3.aligned_rotation(self.hand_rot, axis)


class ScriptedPolicy:
    """Base: a callable ``policy(obs, info) -> action``; ``phase`` tells which phase of the script runs.

    Built from the env only to know the action format (its :class:`ActionMap`: mode, task box, grasp
    command); it never reads the env's hidden properties. A policy notices a new episode by itself: the
    ``info`` of a reset (simulated time 0, or time running backwards) resets its state, so one policy can
    be reused across episodes (pass ``info``; without it, call :meth:`reset` after ``env.reset``).
    Subclasses implement :meth:`act`.
    """

    name = ""
    goal_speed = 0.004  # m per env step (0.2 m/s): how fast the scripts move x_d towards a target

    def __init__(self, env) -> None:
        self.actions: ActionMap = env.unwrapped.actions
        self.action_mode = self.actions.mode
        self.grasp_command = -1.0
        self.phase = 0
        self._last_time: float | None = None

    def reset(self) -> None:
        self.phase = 0
        self._last_time = None

    def __call__(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        time = None if info is None else info.get("time")
        if time is not None:
            if self._last_time is not None and time <= self._last_time:
                self.reset()
            self._last_time = float(time)
        return self.act(obs, info)

    def act(self, obs: np.ndarray, info: dict | None) -> np.ndarray:
        raise NotImplementedError

    def settle_at(self, ob, pos: np.ndarray, rot: np.ndarray, near: float, slow_speed: float) -> np.ndarray | None:
        """Move x_d to (pos, rot) until the hand is within ``near`` of ``pos`` and slower than ``slow_speed``;
        then the next phase starts and None is returned (the caller acts for that phase)."""
        if np.linalg.norm(ob.hand_pos - pos) < near and float(np.linalg.norm(ob.hand_vel)) < slow_speed:
            self.phase += 1
            return None
        return self.action_towards(ob, pos, rot)

    def action_towards(self, ob, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Move x_d towards (pos, rot) at ``goal_speed``; ``ob`` has world-frame goal_pos, goal_rot."""
        if self.action_mode == "goal_absolute":
            # an absolute goal could jump; turn it no faster than goal_delta could (0.05 rad per step)
            delta = se3.so3_log(rot @ ob.goal_rot.T)
            angle = float(np.linalg.norm(delta))
            if angle > MAX_GOAL_ROTATION_STEP:
                rot = se3.so3_exp(delta * (MAX_GOAL_ROTATION_STEP / angle)) @ ob.goal_rot
        step = pos - ob.goal_pos
        dist = float(np.linalg.norm(step))
        if dist > self.goal_speed:
            step *= self.goal_speed / dist
        return self.actions.encode(ob.goal_pos, ob.goal_rot, step, rot, self.grasp_command)


class GraspingPolicy(ScriptedPolicy):
    """What the grasping scripts share: phase 1, x_d to a pre-grasp pose ``approach_offset`` in front of the
    handle along its approach axis (hand z along it); once the hand is there (``near``) and slow
    (``slow_speed``), phase 2, x_d onto the handle, closing the hand within ``near`` of it."""

    approach_offset = 0.06  # m in front of the handle
    near = 0.003  # m
    slow_speed = 0.01  # m/s

    def reset(self) -> None:
        super().reset()
        self.grasp_command = -1.0

    def approach_and_grasp(self, ob, handle_pos: np.ndarray, approach_axis: np.ndarray,
                           rotation: Callable[[], np.ndarray]) -> np.ndarray | None:  # fmt: skip
        """The action of phases 1-2; None once the observation reports the handle grasped (still phase 2:
        the caller starts its next phase) or in a later phase. ``rotation()`` is read once, in phase 0."""
        if self.phase == 0:
            self.rot = rotation()
            self.handle = handle_pos.copy()
            self.pre_grasp = handle_pos - self.approach_offset * approach_axis
            self.grasp_command = -1.0
            self.phase = 1
        if self.phase == 1:
            action = self.settle_at(ob, self.pre_grasp, self.rot, self.near, self.slow_speed)
            if action is not None:
                return action
        if self.phase == 2 and not ob.grasped:
            if np.linalg.norm(ob.hand_pos - self.handle) < self.near:
                self.grasp_command = 1.0
            return self.action_towards(ob, self.handle, self.rot)
        return None
