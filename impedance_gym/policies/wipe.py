"""Wipe scripted policies: a stationary goal depth and a moving goal that senses the normal force.

They read only the observation (the nominal stroke on the nominal table top, the surface normal, the
force band, the measured arm state and wrench) and the robot's own fixed stiffness K_P (150 N/m, a
property of the controller, not of the environment). They never see the table's height offset or its
stiffness.

Both share phase 1 and the stroke speed:
1. pre-contact: x_d 3 cm above the stroke start on the NOMINAL table top (5 mm before the start along
   the stroke), hand z along -normal (into the table); go on once the hand is there (3 mm) and slow
   (1 cm/s).

``stationary-goal`` (the thesis's stationary goal, §5.2): the goal depth is fixed from what a user
"knows": a rigid table at the nominal height. The force K_P (x - x_d) on a rigid table is target force
at the depth ``D = force_target / K_P`` (3.3 cm for 5 N) below the nominal top.
2. press: x_d descends at 2.5 cm/s to D below the nominal top and stays at that depth; after 25 env
   steps (0.5 s) at that depth,
3. stroke: x_d moves along the stroke at 5 cm/s, at the same fixed depth, to 3 cm past the stroke end.
On the real surface the force is the series model ``K_P k_s / (K_P + k_s) (D + h)`` (h the height
offset): too light on a soft or low table, too hard on a high one.

``moving-goal`` (the thesis's moving goal, §4.3, applied to the normal force):
2. press: x_d descends at 2.5 cm/s until the measured normal force exceeds 0.3 N; from then on the
   goal depth is set from the HAND, not from the table: ``x_d = x_e - lambda n`` (n the surface normal,
   x_e the hand), so that at rest the hand pushes ``K_P lambda`` whatever the height and the stiffness;
   ``lambda`` ramps (1 mm per env step) from the goal's lead at the first touch to
   ``force_target / K_P``, then integrates the measured force error,
   ``lambda += 0.3 (force_target - F_n) / K_P`` per env step (the wrench corrects what the static
   model misses: friction, the surface's motion; a single sample under 0.3 N, the light plate
   bouncing off the tip, is skipped). Once |F_n - force_target| < 0.4 tolerance for 5
   consecutive env steps,
3. stroke: x_d advances along the stroke at 5 cm/s while the force is inside 0.8 of the band (it holds
   still, servoing the depth, while it is not), to 3 cm past the stroke end.
"""

from __future__ import annotations

import numpy as np

from impedance_gym.controller import ImpedanceGains
from impedance_gym.policies.base import ArmObservation, ScriptedPolicy
from impedance_gym.tasks.wipe import WIPE_OBS

KP = float(ImpedanceGains().kp[2])  # N/m: the arm's fixed translational stiffness


class WipeObservation(ArmObservation):
    """World-frame quantities a policy needs, read from a Wipe observation."""

    def __init__(self, obs: np.ndarray) -> None:
        super().__init__(obs)
        self.start = self.point(obs[WIPE_OBS["start_rel_pos"]])
        self.end = self.point(obs[WIPE_OBS["end_rel_pos"]])
        self.normal = self.direction(obs[WIPE_OBS["normal_rel"]])
        self.force_target = float(obs[WIPE_OBS["force_target"]])
        self.force_tolerance = float(obs[WIPE_OBS["force_tolerance"]])
        stroke = self.end - self.start
        self.length = float(np.linalg.norm(stroke))
        self.direction_along = stroke / self.length
        self.normal_force = -float(self.force @ self.normal)  # what the hand presses into the table, N

    def wiping_rotation(self) -> np.ndarray:
        return self.aligned_rotation(-self.normal)

    def height(self, point: np.ndarray) -> float:
        """Height of ``point`` above the nominal table top along the normal, m."""
        return float((point - self.start) @ self.normal)

    def along(self, point: np.ndarray) -> float:
        """Position of ``point`` along the stroke from its start, m."""
        return float((point - self.start) @ self.direction_along)

    def stroke_point(self, s: float, height: float) -> np.ndarray:
        return self.start + s * self.direction_along + height * self.normal


class _WipePolicy(ScriptedPolicy):
    approach_height = 0.03  # m above the nominal top
    lead_in = 0.005  # m before the stroke start
    overshoot = 0.03  # m past the stroke end
    press_speed = 0.0005  # m per env step (2.5 cm/s): slow enough that the first touch stays under the torque limits
    stroke_speed = 0.001  # m per env step (5 cm/s)
    slow_speed = 0.01  # m/s

    def _start(self, ob: WipeObservation) -> None:
        self.rot = ob.wiping_rotation()
        self.s_goal = -self.lead_in
        self.pre_contact = ob.stroke_point(self.s_goal, self.approach_height)
        self.phase = 1

    def _approach(self, ob: WipeObservation) -> np.ndarray | None:
        """Phase 1; the action while it lasts, else None."""
        near = np.linalg.norm(ob.hand_pos - self.pre_contact) < 0.003
        if near and np.linalg.norm(ob.hand_vel) < self.slow_speed:
            self.h_goal = ob.height(ob.goal_pos)
            self.phase = 2
            return None
        return self.action_towards(ob, self.pre_contact, self.rot)

    def _advance(self, ob: WipeObservation) -> None:
        self.s_goal = min(self.s_goal + self.stroke_speed, ob.length + self.overshoot)


class StationaryGoalPolicy(_WipePolicy):
    name = "stationary-goal"
    settle_steps = 25

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = WipeObservation(obs)
        if self.phase == 0:
            self._start(ob)
            self.depth = ob.force_target / KP  # rigid table at the nominal height
            self.settled = 0
        if self.phase == 1:
            action = self._approach(ob)
            if action is not None:
                return action
        if self.phase == 2:
            self.h_goal = max(self.h_goal - self.press_speed, -self.depth)
            if self.h_goal <= -self.depth:
                self.settled += 1
                if self.settled >= self.settle_steps:
                    self.phase = 3
        elif self.phase == 3:
            self._advance(ob)
        return self.action_towards(ob, ob.stroke_point(self.s_goal, self.h_goal), self.rot)


class MovingGoalPolicy(_WipePolicy):
    name = "moving-goal"
    contact_force = 0.3  # N
    gain = 0.3  # of the force error / K_P per env step
    ready_fraction = 0.4  # of the tolerance: in band well enough to start the stroke
    ready_steps = 5
    hold_fraction = 0.8  # of the tolerance: outside it the stroke pauses
    max_depth = 0.08  # m: lambda never exceeds this (x_d stays within 0.10 m of the hand)
    ramp_step = 0.001  # m per env step: lambda's ramp after the first touch

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = WipeObservation(obs)
        if self.phase == 0:
            self._start(ob)
            self.touched = False
            self.ready = 0
        if self.phase == 1:
            action = self._approach(ob)
            if action is not None:
                return action
        if not self.touched:
            if ob.normal_force > self.contact_force:
                self.touched = True
                # lambda starts at the goal's current lead below the hand and ramps to force_target / K_P
                self.lam_ramp = max(ob.height(ob.hand_pos) - self.h_goal, 0.0)
                self.lam_i = 0.0
            else:
                self.h_goal -= self.press_speed
                return self.action_towards(ob, ob.stroke_point(self.s_goal, self.h_goal), self.rot)
        error = ob.force_target - ob.normal_force
        nominal = ob.force_target / KP
        if self.lam_ramp < nominal:
            self.lam_ramp = min(self.lam_ramp + self.ramp_step, nominal)
        elif ob.normal_force > self.contact_force:  # a one-sample drop to 0 is the light plate bouncing: skip it
            self.lam_i = float(np.clip(self.lam_i + self.gain * error / KP, -nominal, self.max_depth - nominal))
        self.lam = self.lam_ramp + self.lam_i
        if self.phase == 2:
            self.ready = self.ready + 1 if abs(error) < self.ready_fraction * ob.force_tolerance else 0
            if self.ready >= self.ready_steps:
                self.phase = 3
        elif abs(error) < self.hold_fraction * ob.force_tolerance:
            self._advance(ob)
        self.h_goal = ob.height(ob.hand_pos) - self.lam
        return self.action_towards(ob, ob.stroke_point(self.s_goal, self.h_goal), self.rot)


POLICIES = {"moving-goal": MovingGoalPolicy, "stationary-goal": StationaryGoalPolicy}
