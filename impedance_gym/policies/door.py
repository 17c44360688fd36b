"""DoorOpen scripted policies: the thesis's stationary goal and moving goal along the ScLERP arc (§4.3.3, §5.2.3).

They read only the observation (the knob's pose, the hinge axis, the door angle, the target angle, the
grasped flag, the measured arm state and wrench) and, for the torque-limit check, ``info["max_torque_ratio"]``
-- the robot's own commanded torques. They never see the hinge stiffness.

Both start alike:
1. pre-grasp: x_d 6 cm in front of the knob on its approach axis, hand z along the axis (the least turn from the
   start orientation); go on once the hand is there (3 mm) and slow (1 cm/s);
2. grasp: x_d at the knob's grasp frame; the grasp command goes on once the tip is within 3 mm of it; go on
   once the observation reports the hand grasped.
Then, with T_0 the hand pose at the grasp and the door angle theta_0:

``moving-goal`` (thesis §4.3.3): guiding poses ``x_d(i)`` every 0.04 rad of door angle (2.8 cm of knob
travel) from ScLERP (thesis eq. 4.2, ``C(tau) = A (x) (A* (x) B)^tau``) between T_0 and T_0 turned about the
hinge axis: the screw axis is the hinge and every pose lies on the knob's arc, keeping the hand's pose relative
to the door. x_d moves to the current guiding pose; once the hand has come round to it (its angle about the
hinge within 0.02 rad) the next one becomes current. When the hand stalls short of it (slower than 1 cm/s for
6 steps with x_d in place, or as far ahead as the env's 0.10 m goal offset lets it) a temporary goal
``x_d(temp)`` further along the same screw path is taken: the current guiding pose advanced by ``lambda`` (rad
of door angle), lambda raised by 0.02 rad each time, unless the torque limits are near
(``info["max_torque_ratio"] > 0.95``: then it holds, phase 4). The temporary lead lambda is kept when the hand
reaches the guiding pose and the next one becomes current (each next guiding pose needs at least the same
push), so the script does not stall again at every guiding pose. Phase 3 ends when the last guiding pose
(target angle + 0.05 rad) is reached (phase 4: hold); the env terminates on success first.

``stationary-goal`` (thesis §5.2.3, trial 1): x_d is sent once, after the grasp, to the final knob pose (T_0
turned about the hinge to the target angle) and left there. x_d reaches it along the straight chord (at the
scripts' 4 mm/step, and within 0.10 m / 0.5 rad of the hand), off the arc; the impedance spring then holds the
door short of the target: at rest ``k theta = K_P r^2 sin(d) + 2 K_P sin(d/2)`` with ``d`` the remaining angle
(arm stiffness about the hinge about 224 N m/rad), so it stops about 1.2 degrees short at 10 N m/rad; on
the way the 0.5 rad orientation error it commands drives the wrist and shoulder joints past their torque
limits (peak ratio about 2.9 at the defaults).
"""

from __future__ import annotations

import numpy as np

from impedance_gym import se3
from impedance_gym.policies.base import ArmObservation, GraspingPolicy
from impedance_gym.tasks.door import DOOR_OBS


def rotate_about_axis(pose: np.ndarray, point: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """``pose`` (4x4) turned by ``angle`` about the line through ``point`` along the unit ``axis``."""
    r = se3.so3_exp(np.asarray(axis, dtype=float) * angle)
    return se3.make_transform(r @ pose[:3, :3], point + r @ (pose[:3, 3] - point))


def guiding_poses(start: np.ndarray, hinge_pos: np.ndarray, hinge_axis: np.ndarray, angle: float,
                  n: int) -> np.ndarray:
    """(n, 4, 4) ScLERP guiding poses from ``start`` to ``start`` turned by ``angle`` about the hinge line."""
    return se3.sclerp_path(start, rotate_about_axis(start, hinge_pos, hinge_axis, angle), n)


class DoorObservation(ArmObservation):
    """World-frame quantities a policy needs, read from a DoorOpen observation."""

    def __init__(self, obs: np.ndarray) -> None:
        super().__init__(obs)
        self.knob_pos = self.point(obs[DOOR_OBS["knob_rel_pos"]])
        self.knob_axis = self.direction(obs[DOOR_OBS["knob_rel_axis"]])
        self.hinge_pos = self.point(obs[DOOR_OBS["hinge_rel_pos"]])
        self.hinge_axis = self.direction(obs[DOOR_OBS["hinge_rel_axis"]])
        self.door_angle = float(obs[DOOR_OBS["door_angle"]])
        self.target_angle = float(obs[DOOR_OBS["target_angle"]])
        self.grasped = bool(obs[DOOR_OBS["grasped"]] > 0.5)

    def grasp_rotation(self) -> np.ndarray:
        """The hand's current orientation turned the least so that its z axis lies along the knob's approach axis."""
        return self.aligned_rotation(self.knob_axis)

    def angle_about_hinge(self, reference: np.ndarray) -> float:
        """Signed angle (rad, about the hinge axis) from ``reference`` to the hand, both seen from the axis."""
        a = self.hinge_axis

        def radial(p: np.ndarray) -> np.ndarray:
            v = p - self.hinge_pos
            return v - (v @ a) * a

        u, v = radial(reference), radial(self.hand_pos)
        return float(np.arctan2(np.cross(u, v) @ a, u @ v))


class _DoorPolicy(GraspingPolicy):
    """Phases 1 (pre-grasp, 6 cm in front of the knob) and 2 (grasp), shared; subclasses implement
    ``open_door`` (phase 3 onward)."""

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = DoorObservation(obs)
        action = self.approach_and_grasp(ob, ob.knob_pos, ob.knob_axis, ob.grasp_rotation)
        if action is not None:
            return action
        if self.phase == 2:  # just grasped
            self.start = ob.hand_pose()  # T_0: the hand pose at the grasp
            self.start_angle = ob.door_angle
            self.hinge_pos, self.hinge_axis = ob.hinge_pos.copy(), ob.hinge_axis.copy()
            self.phase = 3
            self.begin_opening(ob)
        return self.open_door(ob, info or {})

    def pose_at(self, angle: float) -> np.ndarray:
        """The hand pose on the arc at door ``angle``: T_0 turned about the hinge by angle - theta_0."""
        return rotate_about_axis(self.start, self.hinge_pos, self.hinge_axis, angle - self.start_angle)

    def begin_opening(self, ob: DoorObservation) -> None:
        raise NotImplementedError

    def open_door(self, ob: DoorObservation, info: dict) -> np.ndarray:
        raise NotImplementedError


class StationaryGoalPolicy(_DoorPolicy):
    name = "stationary-goal"

    def begin_opening(self, ob: DoorObservation) -> None:
        self.final = self.pose_at(ob.target_angle)  # the final knob pose

    def open_door(self, ob: DoorObservation, info: dict) -> np.ndarray:
        return self.action_towards(ob, self.final[:3, 3], self.final[:3, :3])


class StationaryGoalOncePolicy(StationaryGoalPolicy):
    """The truly stationary goal (thesis §5.2.3 as the thesis set it up): x_d written ONCE, right after the
    grasp, at the final knob pose through the env's ``set_goal`` and then left alone (zero goal motion).

    Unlike ``stationary-goal`` it does not ramp x_d along the chord at the scripts' 4 mm/step. ``set_goal`` and
    every later action keep x_d within the env's ``max_goal_offset`` / ``max_goal_angle`` of the hand, so the
    goal is stationary only when those do not bind: the final pose lies about 0.36 m and 0.52 rad from the hand
    at the grasp, so run it with e.g. ``max_goal_offset=1.0, max_goal_angle=pi`` (:data:`UNCLAMPED`; the report
    does). With the default clamp (0.10 m, 0.5 rad) x_d is clamped toward the hand at every step: a
    ramp again, of another shape."""

    name = "stationary-goal-once"

    def __init__(self, env) -> None:
        super().__init__(env)
        self._env = env.unwrapped  # only for set_goal, once per episode

    def begin_opening(self, ob: DoorObservation) -> None:
        super().begin_opening(ob)
        self._env.set_goal(self.final[:3, 3], self.final[:3, :3])


UNCLAMPED = {"max_goal_offset": 1.0, "max_goal_angle": float(np.pi)}  # env kwargs: the goal clamp never binds


class MovingGoalPolicy(_DoorPolicy):
    name = "moving-goal"
    guide_spacing = 0.04  # rad of door angle between guiding poses (2.8 cm of knob travel)
    end_margin = 0.05  # rad: the last guiding pose lies this far past the target angle
    reach_tolerance = 0.02  # rad: the hand has come round to a guiding pose (within 1.4 cm)
    lambda_step = 0.02  # rad of door angle per raise of the temporary goal's lead
    lambda_max = 0.5  # rad
    settle_steps = 6
    torque_ratio_limit = 0.95

    def begin_opening(self, ob: DoorObservation) -> None:
        span = ob.target_angle + self.end_margin - self.start_angle
        n = max(2, int(np.ceil(span / self.guide_spacing)) + 1)
        # ScLERP between the grasp pose and its turn about the hinge (thesis eq. 4.2)
        self.guides = guiding_poses(self.start, self.hinge_pos, self.hinge_axis, span, n)
        self.guide_angles = self.start_angle + np.linspace(0.0, span, n)  # door angle of each guiding pose
        # the same screw carried on past the last guide, for the temporary goals
        self.far_angle = span + self.lambda_max
        self.far = rotate_about_axis(self.start, self.hinge_pos, self.hinge_axis, self.far_angle)
        self.index = 1
        self.lam = 0.0
        self.slow_steps = 0
        self.raises = 0

    def temporary_goal(self) -> np.ndarray:
        """x_d(temp): the current guiding pose advanced by lambda along the ScLERP screw (eq. 4.2)."""
        tau = min(1.0, (self.guide_angles[self.index] - self.start_angle + self.lam) / self.far_angle)
        return se3.sclerp(self.start, self.far, tau)

    def open_door(self, ob: DoorObservation, info: dict) -> np.ndarray:
        if self.phase == 3:
            hand_angle = self.start_angle + ob.angle_about_hinge(self.start[:3, 3])  # door angle the hand is at
            last = len(self.guides) - 1
            while self.index <= last and hand_angle >= self.guide_angles[self.index] - self.reach_tolerance:
                self.index += 1  # reached: the next guiding pose becomes current
                self.slow_steps = 0
            if self.index > last:
                self.index = last
                self.phase = 4
            else:
                target = self.guides[self.index] if self.lam == 0.0 else self.temporary_goal()
                # x_d in place, or as far ahead as the env lets it (max_goal_offset from the hand)
                in_place = (np.linalg.norm(ob.goal_pos - target[:3, 3]) < 1e-3
                            or np.linalg.norm(ob.goal_pos - ob.hand_pos) > 0.98 * self.actions.max_offset)
                slow = float(np.linalg.norm(ob.hand_vel)) < self.slow_speed
                self.slow_steps = self.slow_steps + 1 if (slow and in_place) else 0
                if self.slow_steps >= self.settle_steps:  # stalled short of the guiding pose
                    ratio = float(info.get("max_torque_ratio", 0.0))
                    if ratio < self.torque_ratio_limit and self.lam + self.lambda_step <= self.lambda_max:
                        self.lam += self.lambda_step
                        self.raises += 1
                        self.slow_steps = 0
                        target = self.temporary_goal()
                    else:
                        self.phase = 4
                if self.phase == 3:
                    return self.action_towards(ob, target[:3, 3], target[:3, :3])
        if self.hold is None:
            self.hold = (ob.goal_pos.copy(), ob.goal_rot.copy())
        return self.action_towards(ob, *self.hold)

    def reset(self) -> None:
        super().reset()
        self.hold = None


POLICIES = {"moving-goal": MovingGoalPolicy, "stationary-goal": StationaryGoalPolicy,
            "stationary-goal-once": StationaryGoalOncePolicy}
