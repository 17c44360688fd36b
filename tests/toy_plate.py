"""A toy task defined entirely outside the package (this module and ``toy_plate.xml``).

It proves the extension point: ``gym.make("toy_plate:TogglePlate-v0")``, the CLI, sweeps and the demo pick it
up with no edit to a shared file. Push a spring plate (k sampled per reset) down by 95 % of its 1 cm travel.
A stationary goal at the end of the travel stops where K_P (d - x) = k x; the moving goal keeps pushing.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from impedance_gym.policies.base import ArmObservation, ScriptedPolicy
from impedance_gym.registration import register_task
from impedance_gym.rewards import tolerance
from impedance_gym.tasks.base import Experiment, ProgressMetric, SpringJoint, Task
from impedance_gym.validation import check_range

TRAVEL = 0.01  # m
PLATE_TOP = np.array([0.61, 0.0, 0.685])  # m, world, at rest


class TogglePlateTask(Task):
    """Push a spring plate down (toy task for the extension tests).

    ## Arguments
    | kwarg | default | meaning |
    |---|---|---|
    | ``stiffness`` | 300.0 | plate spring, N/m (> 0), or a (low, high) range |
    {common argument rows}
    """

    scene_file = str(Path(__file__).with_name("toy_plate.xml"))
    task_box = (np.array([0.4, -0.2, 0.6]), np.array([0.8, 0.2, 1.0]))
    observation_size = 4
    tracked_joints = ("plate_slide",)
    progress = ProgressMetric("plate_travel", "plate travel", "mm", 1e3)
    property_ranges = {"stiffness": (100.0, 600.0)}

    def __init__(self, stiffness: float | tuple[float, float] = 300.0) -> None:
        self.spring = SpringJoint("plate_slide", check_range("stiffness", stiffness, positive=True), 1.0,
                                  (0.0, TRAVEL))  # fmt: skip

    def bind(self, sim) -> None:
        super().bind(sim)
        self.spring.bind(sim)

    def initialize_episode(self, model, data, rng) -> dict:
        return {"env_stiffness": self.spring.initialize(model, rng)}

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        return np.concatenate([hand_rot.T @ (PLATE_TOP - hand_pos), [self.spring.position(self.sim.data)]])

    def potential(self) -> float:
        reach = tolerance(math.dist(self.tip, PLATE_TOP), (0.0, 0.002), 0.2)
        return reach + 2.0 * min(1.0, self.spring.position(self.sim.data) / TRAVEL)

    def progress_target(self) -> float:
        return 0.95 * TRAVEL

    def evaluate(self):
        travel = self.spring.position(self.sim.data)
        return {}, {"is_success": bool(self.tracked_max() >= 0.95 * TRAVEL), "plate_travel": travel,
                    "env_stiffness": self.spring.stiffness}  # fmt: skip


class _Toy(ScriptedPolicy):
    depth_step = 0.0

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        ob = ArmObservation(obs)
        top = ob.point(obs[39:42])
        if self.phase == 0:
            self.rot, self.depth, self.phase = ob.hand_rot.copy(), TRAVEL, 1
        elif self.depth_step and abs(float(ob.hand_vel[2])) < 0.005:
            self.depth += self.depth_step  # the hand rests: push further (the moving goal)
        return self.action_towards(ob, top - np.array([0.0, 0.0, self.depth]), self.rot)


class StationaryGoal(_Toy):
    name = "stationary-goal"


class MovingGoal(_Toy):
    name = "moving-goal"
    depth_step = 0.002


TogglePlateEnv = register_task(
    TogglePlateTask, env_id="TogglePlate-v0", max_episode_steps=150,
    policies={"moving-goal": MovingGoal, "stationary-goal": StationaryGoal},
    experiments=(Experiment("toy", "TogglePlate-v0", "-", (300.0,), "N/m", "toy_plate_demo.png"),),
)  # fmt: skip
