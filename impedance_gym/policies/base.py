"""What every scripted policy shares: turning a target goal pose into an action of the env's action mode."""

from __future__ import annotations

import numpy as np

from impedance_gym import se3
from impedance_gym.env import GOAL_ABSOLUTE_ANGLE, MAX_GOAL_ROTATION_STEP, MAX_GOAL_STEP, OBS


class ArmObservation:
    """World-frame arm quantities read from the shared part of an observation (``impedance_gym.env.OBS``).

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
        z = self.hand_rot[:, 2]
        axis = axis / np.linalg.norm(axis)
        cross = np.cross(z, axis)
        angle = float(np.arctan2(np.linalg.norm(cross), z @ axis))
        if angle < 1e-9:
            return self.hand_rot
        return se3.so3_exp(cross / np.linalg.norm(cross) * angle) @ self.hand_rot


class ScriptedPolicy:
    """Base: a callable ``policy(obs, info) -> action``; ``phase`` tells which phase of the script runs.

    Built from the env only to know the action format (mode, task box, grasp command); it never reads
    the env's hidden properties.
    """

    name = ""

    def __init__(self, env) -> None:
        u = env.unwrapped
        self.action_mode = u.action_mode
        self.task_box = u.task_box()
        self.nominal_rotation = u.nominal_goal_rotation()  # fixed per env: the goal_absolute reference
        self.has_grasp = u.grasp_body is not None
        self.grasp_command = -1.0
        self.phase = 0

    def reset(self) -> None:
        self.phase = 0

    goal_speed = 0.004  # m per env step (0.2 m/s): how fast the scripts move x_d towards a target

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
        rotation = se3.so3_log(rot @ ob.goal_rot.T)  # world frame
        if self.action_mode == "goal_absolute":
            low, high = self.task_box
            normalised = np.clip(2.0 * (ob.goal_pos + step - low) / (high - low) - 1.0, -1.0, 1.0)
            relative = se3.so3_log(rot @ self.nominal_rotation.T)  # world frame, |.| <= pi
            action = np.concatenate([normalised, relative / GOAL_ABSOLUTE_ANGLE])
        else:
            dpos = step / MAX_GOAL_STEP
            drot = rotation / MAX_GOAL_ROTATION_STEP
            # keep the direction: scale each part as a whole into the unit box
            dpos /= max(1.0, float(np.abs(dpos).max()))
            drot /= max(1.0, float(np.abs(drot).max()))
            action = np.concatenate([dpos, drot])
            if self.action_mode == "variable_impedance":
                action = np.concatenate([action, np.zeros(6)])  # scale 4**0 = 1: the fixed K_P
        if self.has_grasp:
            action = np.concatenate([action, [self.grasp_command]])
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def __call__(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        raise NotImplementedError


