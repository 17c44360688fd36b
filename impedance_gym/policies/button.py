"""ButtonPress scripted policies: the thesis's stationary goal and moving goal (§4.3.1, §5.2.1).

They read only the observation (the button's pose and axis, the measured arm state and wrench) and,
for the torque-limit check, ``info["max_torque_ratio"]`` -- the robot's own commanded torques. They
never see the button's stiffness.

``moving-goal`` (thesis §4.3.1):
1. pre-press: x_d 2 cm above the cap on the button axis, hand z along the axis; go on once the
   hand is there (2 mm) and slow (1 cm/s);
2. press: ``x_dp = x_ep + lambda * omega_b`` (eq. 4.1) with x_ep the hand's point on the button
   axis; lambda starts at 5 mm and is raised by 3 mm each time the hand has come to rest (slower
   than 1 cm/s for 6 consecutive steps since the last raise), unless the torque limits are near
   (max |tau_i|/limit_i > 0.95: then it gives up, phase 3). The end of travel is sensed as a jump in
   the stiffness the hand meets: after a raise the hand, pushing with more than 0.2 N, came to rest
   less than 5 % of the raise further on (with x_d = x_ep + lambda omega_b the push is K_P lambda, so
   a spring k lets the hand advance K_P/k of the raise: the environment is then stiffer than
   20 K_P = 3,000 N/m); or the force passed 40 N;
3. retract: x_d back to the pre-press pose (the initial x_d).

``stationary-goal`` (thesis §5.2.1, trial 1): x_d is placed once at the end of the button
(cap top + nominal 5 mm travel along the axis) and left there.

``stationary-goal-beyond`` (thesis §5.2.1, trials 2 and 3; ButtonPress only, not in the sweeps' policy list):
x_d is placed once 5 cm beyond the end of the button (cap top + 5 mm + 5 cm along the axis); "the
manipulator retracts back as it reaches the end of the button using position feedback": once the hand's
point on the axis is 95 % of the nominal travel past the cap top, x_d goes back to 2 cm above the cap.
Both are :class:`StationaryGoalPolicy`; ``StationaryGoalPolicy(env, beyond=..., retract=...)`` sets the
goal depth past the nominal end (m) and the retract for any other trial.
"""

from __future__ import annotations

import numpy as np

from impedance_gym.policies.base import ArmObservation, ScriptedPolicy
from impedance_gym.tasks.button import BUTTON_OBS

NOMINAL_TRAVEL = 0.005  # m: what a user "knows" of the button's depth (thesis: 5 mm)


class ButtonObservation(ArmObservation):
    """World-frame quantities a policy needs, read from a ButtonPress observation."""

    def __init__(self, obs: np.ndarray) -> None:
        super().__init__(obs)
        self.button_top = self.point(obs[BUTTON_OBS["button_rel_pos"]])
        self.axis = self.direction(obs[BUTTON_OBS["button_rel_axis"]])

    def pressing_rotation(self) -> np.ndarray:
        return self.aligned_rotation(self.axis)


class StationaryGoalPolicy(ScriptedPolicy):
    """x_d placed once ``beyond`` (m) past the nominal end of travel; with ``retract``, x_d goes back to
    ``retract_offset`` above the cap once the hand is ``reached_fraction`` of the nominal travel deep."""

    name = "stationary-goal"
    beyond = 0.0  # m past the nominal end of travel (trial 1: 0, the goal at the end)
    retract = False
    reached_fraction = 0.95  # of the nominal travel: "as it reaches the end of the button"
    retract_offset = 0.02  # m above the cap (the moving goal's pre-press pose)

    def __init__(self, env, beyond: float | None = None, retract: bool | None = None) -> None:
        super().__init__(env)
        if beyond is not None:
            self.beyond = float(beyond)
        if retract is not None:
            self.retract = bool(retract)

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = ButtonObservation(obs)
        if self.phase == 0:
            self.target = ob.button_top + (NOMINAL_TRAVEL + self.beyond) * ob.axis
            self.back = ob.button_top - self.retract_offset * ob.axis
            self.rot = ob.pressing_rotation()
            self.phase = 2
        if self.phase == 2 and self.retract:
            s = float((ob.hand_pos - ob.button_top) @ ob.axis)
            if s >= self.reached_fraction * NOMINAL_TRAVEL:
                self.phase = 3
        return self.action_towards(ob, self.back if self.phase == 3 else self.target, self.rot)


class StationaryGoalBeyondPolicy(StationaryGoalPolicy):
    """Thesis §5.2.1 trials 2 and 3: x_d 5 cm beyond the end of the button, retract on reaching the end."""

    name = "stationary-goal-beyond"
    beyond = 0.05
    retract = True


class MovingGoalPolicy(ScriptedPolicy):
    name = "moving-goal"
    approach_offset = 0.02  # m above the cap
    lambda_start = 0.005  # m
    lambda_step = 0.003  # m per raise
    settle_steps = 6  # consecutive slow env steps (after the last raise) for the hand to count as at rest
    slow_speed = 0.01  # m/s
    stall_ratio = 0.05  # advance / raise below which the end of travel is sensed
    contact_force = 0.2  # N
    force_limit = 40.0  # N
    torque_ratio_limit = 0.95

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = ButtonObservation(obs)
        if self.phase == 0:
            self.rot = ob.pressing_rotation()
            self.pre_press = ob.button_top - self.approach_offset * ob.axis
            self.lam = self.lambda_start
            self.rest_advance: float | None = None  # hand advance s at rest before the last raise
            self.slow_steps = 0
            self.phase = 1
        speed = float(np.linalg.norm(ob.hand_vel))
        if self.phase == 1:
            action = self.settle_at(ob, self.pre_press, self.rot, 0.002, self.slow_speed)
            if action is not None:
                return action
        if self.phase == 2:
            # hand position along the axis, measured from the cap top; force the hand exerts along the axis
            s = float((ob.hand_pos - ob.button_top) @ ob.axis)
            f = float(ob.force @ ob.axis)
            ratio = float(info.get("max_torque_ratio", 0.0)) if info else 0.0
            self.slow_steps = self.slow_steps + 1 if speed < self.slow_speed else 0
            at_rest = self.slow_steps >= self.settle_steps
            if f > self.force_limit:
                self.phase = 3
            elif at_rest:
                advance = None if self.rest_advance is None else s - self.rest_advance
                if advance is not None and f > self.contact_force and advance < self.stall_ratio * self.lambda_step:
                    self.phase = 3  # the end of travel: the hand no longer yields to a raise of lambda
                elif ratio < self.torque_ratio_limit:
                    self.rest_advance = s
                    self.lam += self.lambda_step
                    self.slow_steps = 0
                else:
                    self.phase = 3  # at the torque limits: give up and let go
            if self.phase == 2:
                on_axis = ob.button_top + s * ob.axis  # x_ep: the hand's point on the button axis
                return self.action_towards(ob, on_axis + self.lam * ob.axis, self.rot)
        return self.action_towards(ob, self.pre_press, self.rot)


POLICIES = {"moving-goal": MovingGoalPolicy, "stationary-goal": StationaryGoalPolicy,
            "stationary-goal-beyond": StationaryGoalBeyondPolicy}
