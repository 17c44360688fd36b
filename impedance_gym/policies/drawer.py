"""DrawerPull scripted policies: a stationary goal and a moving goal that senses the resistance (issue 14).

They read only the observation (the handle's position, the pull direction, the drawer's opening and travel,
the grasped flag, the measured arm state and wrench) and, for the torque-limit check,
``info["max_torque_ratio"]`` -- the robot's own commanded torques. They never see the friction, the
soft-close spring or the damping.

Both start alike:
1. pre-grasp: x_d 6 cm back from the handle along its approach axis, hand z along that axis (into the
   drawer and 45 degrees down; the least turn from the start orientation); go on once the hand is there
   (3 mm) and slow (1 cm/s);
2. grasp: x_d at the handle; the grasp command goes on once the tip is within 3 mm of it; go on once the
   observation reports the hand grasped.
Then, with ``x_0`` the hand's position at the grasp and ``u`` the pull direction, ``s = (x - x_0) . u``
the hand's advance along the slide:

``moving-goal`` (as ButtonPress's moving goal, thesis §4.3.1 eq. 4.1, pulling instead of pressing):
3. pull: ``x_d = x_0 + (s + lambda) u``, the hand's own point on the slide line led by ``lambda``: the
   impedance pulls with ``K_P lambda`` (less what the damping takes while it moves). lambda starts at
   2 cm (3 N) and is raised by 1 cm (1.5 N) each time the drawer has stalled short of the travel: the hand
   slower than 5 cm/s for 6 consecutive steps since the last raise (at rest, or crawling because the pull
   barely exceeds the resistance) while the wrist sensor feels the drawer hold it back (the measured pull
   along ``u`` at least half of ``K_P lambda``: a hand that is merely slow, e.g. after losing the handle,
   is not pulled harder), up to 9.5 cm (14 N, within the env's 0.10 m goal offset), unless the
   torque limits are near (``info["max_torque_ratio"] > 0.95``). At the largest lead, or at the torque
   limits, it keeps pulling while the drawer still moves and holds where the hand is once it has come to
   rest (slower than 1 cm/s for 6 steps; phase 4). The lead is kept once the drawer slides: Coulomb
   friction does not drop with speed, so the pull that broke it loose keeps it going; the scripts' goal
   speed (0.2 m/s) bounds how fast it comes. The env ends the episode on success (95 % of the travel).

``stationary-goal``: x_d is sent once, after the grasp, to the nominal open position ``x_0 + travel u`` and
left there (rate-limited like every script). The drawer stalls where ``K_P (d - x) = F_friction + k x``
(:func:`impedance_gym.tasks.drawer.stall_opening`), short of 95 % of the travel for any friction above
about 0.5 N.
"""

from __future__ import annotations

import numpy as np

from impedance_gym.policies.base import ArmObservation, GraspingPolicy
from impedance_gym.tasks.drawer import DRAWER_OBS

KP = 150.0  # N/m: the arm's fixed translational stiffness (a property of the robot, not of the drawer)


class DrawerObservation(ArmObservation):
    """World-frame quantities a policy needs, read from a DrawerPull observation."""

    def __init__(self, obs: np.ndarray) -> None:
        super().__init__(obs)
        self.handle_pos = self.point(obs[DRAWER_OBS["handle_rel_pos"]])
        self.handle_axis = self.direction(obs[DRAWER_OBS["handle_rel_axis"]])
        self.pull_axis = self.direction(obs[DRAWER_OBS["pull_rel_axis"]])
        self.opening = float(obs[DRAWER_OBS["drawer_opening"]])
        self.travel = float(obs[DRAWER_OBS["travel"]])
        self.grasped = bool(obs[DRAWER_OBS["grasped"]] > 0.5)

    def grasp_rotation(self) -> np.ndarray:
        """The hand's current orientation turned the least so that its z axis lies along the handle's approach axis."""
        return self.aligned_rotation(self.handle_axis)


class _DrawerPolicy(GraspingPolicy):
    """Phases 1 (pre-grasp, 6 cm in front of the handle) and 2 (grasp), shared; subclasses implement ``pull``
    (phase 3 onward)."""

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = DrawerObservation(obs)
        action = self.approach_and_grasp(ob, ob.handle_pos, ob.handle_axis, ob.grasp_rotation)
        if action is not None:
            return action
        if self.phase == 2:  # just grasped
            self.start = ob.hand_pos.copy()  # x_0: the hand at the grasp
            self.axis = ob.pull_axis.copy()
            self.phase = 3
            self.begin_pull(ob)
        return self.pull(ob, info or {})

    def advance(self, ob: DrawerObservation) -> float:
        """s: the hand's advance along the slide since the grasp (m)."""
        return float((ob.hand_pos - self.start) @ self.axis)

    def begin_pull(self, ob: DrawerObservation) -> None:
        raise NotImplementedError

    def pull(self, ob: DrawerObservation, info: dict) -> np.ndarray:
        raise NotImplementedError


class StationaryGoalPolicy(_DrawerPolicy):
    name = "stationary-goal"

    def begin_pull(self, ob: DrawerObservation) -> None:
        self.target = self.start + ob.travel * self.axis  # the nominal open position

    def pull(self, ob: DrawerObservation, info: dict) -> np.ndarray:
        return self.action_towards(ob, self.target, self.rot)


class MovingGoalPolicy(_DrawerPolicy):
    name = "moving-goal"
    lambda_start = 0.02  # m (3 N)
    lambda_step = 0.01  # m (1.5 N) per raise
    lambda_max = 0.095  # m: within the env's 0.10 m goal offset
    settle_steps = 6  # consecutive slow env steps (after the last raise) for the hand to count as stalled
    crawl_speed = 0.05  # m/s: slower than this the drawer counts as stalled (at rest, or crawling)
    torque_ratio_limit = 0.95

    def reset(self) -> None:
        super().reset()
        self.lam = 0.0
        self.raises = 0
        self.pull_force = 0.0
        self.hold: np.ndarray | None = None

    def begin_pull(self, ob: DrawerObservation) -> None:
        self.lam = self.lambda_start
        self.slow_steps = self.rest_steps = 0
        self.raises = 0

    def pull(self, ob: DrawerObservation, info: dict) -> np.ndarray:
        s = self.advance(ob)
        self.pull_force = float(ob.force @ self.axis)  # what the hand pulls with along the slide (wrist F/T)
        if self.phase == 3:
            speed = float(np.linalg.norm(ob.hand_vel))
            self.slow_steps = self.slow_steps + 1 if speed < self.crawl_speed else 0
            self.rest_steps = self.rest_steps + 1 if speed < self.slow_speed else 0
            held_back = self.pull_force >= 0.5 * KP * self.lam  # sensed: the drawer resists the lead
            if self.slow_steps >= self.settle_steps and held_back and ob.opening < ob.travel:
                ratio = float(info.get("max_torque_ratio", 0.0))
                if ratio < self.torque_ratio_limit and self.lam < self.lambda_max:
                    self.lam = min(self.lam + self.lambda_step, self.lambda_max)  # stalled: pull harder
                    self.raises += 1
                    self.slow_steps = self.rest_steps = 0
                elif self.rest_steps >= self.settle_steps:
                    self.phase = 4  # at rest at the torque limits or the largest lead: hold
            if self.phase == 3:
                return self.action_towards(ob, self.start + (s + self.lam) * self.axis, self.rot)
        if self.hold is None:
            self.hold = ob.hand_pos.copy()
        return self.action_towards(ob, self.hold, self.rot)


POLICIES = {"moving-goal": MovingGoalPolicy, "stationary-goal": StationaryGoalPolicy}
