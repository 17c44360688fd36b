"""SwitchToggle scripted policies: a stationary goal and a moving goal that feels the detent.

They read only the observation (the switch's press point, press direction and pivot, the measured arm
state and wrench, the toggled flag) and, for the torque-limit check, ``info["max_torque_ratio"]``. They never
see the detent torque, the throw or the spring.

``moving-goal`` (the button's moving goal, thesis §4.3.1, with a different end test):
1. pre-press: x_d 2 cm above the press point (the paddle at its centre) along the press direction, hand z
   along it; go on once the hand is there (2 mm) and slow (1 cm/s);
2. press: ``x_dp = x_ep + lambda * omega`` (eq. 4.1) with x_ep the hand's point on the press line; lambda
   starts at 5 mm and is raised by 3 mm each time the hand has come to rest (slower than 1 cm/s, and the
   force changing by less than 0.2 N or 5 % from one step to the next, for 6 consecutive steps since the
   last raise), unless the torque limits are near (max |tau_i|/limit_i > 0.95:
   it gives up, phase 3). The detent is sensed as the collapse of the force: after pressing with more
   than 0.3 N the force along the press direction has fallen below 30 % of its largest value this press
   (the rocker has passed the centre and snapped away from the probe); or the observation's toggled flag
   is set (a light switch snapped over by the first touch, before any steady press); or the force passed
   40 N;
3. retract: x_d back to the pre-press pose at the fastest goal_delta step (1 cm per env step), so that the
   hand, which the deep goal of phase 2 still pulls down, does not follow the paddle onto its end stop.

``stationary-goal``: x_d is placed once where the press point is with the rocker on its on stop for the
nominal 0.35 rad throw, pushed a nominal 5 mm further along the press direction ("press firmly"), and left
there.
"""

from __future__ import annotations

import math

import numpy as np

from impedance_gym.actions import MAX_GOAL_STEP
from impedance_gym.policies.base import ArmObservation, ScriptedPolicy
from impedance_gym.tasks.switch import PRESS_ARM, SWITCH_OBS

NOMINAL_HALF_THROW = 0.175  # rad: what a user "knows" of the throw (0.35 rad stop to stop)
PRESS_DEPTH = 0.005  # m: the stationary goal's push past the nominal on position


class SwitchObservation(ArmObservation):
    """World-frame quantities a policy needs, read from a SwitchToggle observation."""

    def __init__(self, obs: np.ndarray) -> None:
        super().__init__(obs)
        self.press_point = self.point(obs[SWITCH_OBS["press_rel_pos"]])
        self.axis = self.direction(obs[SWITCH_OBS["press_rel_axis"]])
        self.pivot = self.point(obs[SWITCH_OBS["pivot_rel_pos"]])
        self.toggled = bool(obs[SWITCH_OBS["toggled"]] > 0.5)

    def pressing_rotation(self) -> np.ndarray:
        return self.aligned_rotation(self.axis)


class StationaryGoalPolicy(ScriptedPolicy):
    name = "stationary-goal"

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = SwitchObservation(obs)
        if self.phase == 0:
            # the press point's drop from the centre position to the on stop, for the nominal throw
            drop = PRESS_ARM * math.sin(NOMINAL_HALF_THROW)
            self.target = ob.press_point + (drop + PRESS_DEPTH) * ob.axis
            self.rot = ob.pressing_rotation()
            self.phase = 2
        return self.action_towards(ob, self.target, self.rot)


class MovingGoalPolicy(ScriptedPolicy):
    name = "moving-goal"
    approach_offset = 0.02  # m above the press point
    lambda_start = 0.005  # m
    lambda_step = 0.003  # m per raise
    settle_steps = 6  # consecutive slow env steps (after the last raise) for the hand to count as at rest
    slow_speed = 0.01  # m/s
    steady_force, steady_fraction = 0.2, 0.05  # N, and of the force: the largest change from the last step
    contact_force = 0.3  # N: pressing at all
    collapse_fraction = 0.3  # the force below this fraction of its peak: past the detent
    force_limit = 40.0  # N
    torque_ratio_limit = 0.95

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = SwitchObservation(obs)
        if self.phase == 0:
            self.rot = ob.pressing_rotation()
            self.pre_press = ob.press_point - self.approach_offset * ob.axis
            self.lam = self.lambda_start
            self.rest_force = 0.0  # largest force of a steady press so far
            self.last_force = 0.0
            self.slow_steps = 0
            self.phase = 1
        speed = float(np.linalg.norm(ob.hand_vel))
        if self.phase == 1:
            action = self.settle_at(ob, self.pre_press, self.rot, 0.002, self.slow_speed)
            if action is not None:
                return action
        if self.phase == 2:
            s = float((ob.hand_pos - ob.press_point) @ ob.axis)  # hand along the press line
            f = float(ob.force @ ob.axis)  # force the hand exerts along it
            ratio = float(info.get("max_torque_ratio", 0.0)) if info else 0.0
            # at rest: slow, and the force steady (an impact's bounces are neither)
            steady = abs(f - self.last_force) < max(self.steady_force, self.steady_fraction * abs(f))
            self.slow_steps = self.slow_steps + 1 if speed < self.slow_speed and steady else 0
            self.last_force = f
            at_rest = self.slow_steps >= self.settle_steps
            if at_rest and f > self.contact_force:
                self.rest_force = max(self.rest_force, f)  # a steady press (not an impact's spike)
            collapsed = self.rest_force > 0.0 and f < self.collapse_fraction * self.rest_force
            if collapsed or ob.toggled or f > self.force_limit:
                self.phase = 3
            elif at_rest:
                if ratio < self.torque_ratio_limit:
                    self.lam += self.lambda_step
                    self.slow_steps = 0
                else:
                    self.phase = 3  # at the torque limits: give up and let go
            if self.phase == 2:
                on_line = ob.press_point + s * ob.axis  # x_ep: the hand's point on the press line
                return self.action_towards(ob, on_line + self.lam * ob.axis, self.rot)
        return self.retract(ob)

    def retract(self, ob: SwitchObservation) -> np.ndarray:
        """x_d towards the pre-press pose at the largest goal_delta step (1 cm per env step)."""
        step = self.pre_press - ob.goal_pos
        dist = float(np.linalg.norm(step))
        if dist > MAX_GOAL_STEP:
            step *= MAX_GOAL_STEP / dist
        return self.actions.encode(ob.goal_pos, ob.goal_rot, step, self.rot, self.grasp_command)


POLICIES = {"moving-goal": MovingGoalPolicy, "stationary-goal": StationaryGoalPolicy}
