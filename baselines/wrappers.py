"""Training-time reward wrappers for the PPO baselines (never part of the evaluation env).

``ContactForceCost``: a per-step cost on the contact force the hand exerts, for tasks whose own
``force_penalty`` charges nothing (they state no needed force: KnobTurn-v0, DoorOpen-v0) or whose margin (2 N
above the need) is coarser than the scripted policy's forces (the knob's script grasps and turns with 0.4 N).
``reward -= weight * min(1, max(0, F - threshold) / scale)`` with F the step's peak contact force (every
physics step, the env's ``sim.step_peak_force``), in ``info["reward_contact_force"]``. A config enables it with
``"force_cost": {"threshold": N, "scale": N, "weight": w}``; ``train_ppo.py`` wraps the training envs and the
warm start's demonstration envs, and ``evaluate_policy.py`` never does.
"""

from __future__ import annotations

from typing import Any

import gymnasium

KEYS = ("threshold", "scale", "weight")


def check_force_cost(config: dict[str, Any]) -> dict[str, float]:
    if not isinstance(config, dict) or set(config) != set(KEYS):
        raise SystemExit(f"force_cost must be an object with the keys {KEYS}, got {config!r}")
    out = {}
    for key in KEYS:
        value = config[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0 or (key == "scale" and
                                                                                            value <= 0):
            raise SystemExit(f"force_cost.{key} must be a number >= 0 (scale > 0), got {value!r}")
        out[key] = float(value)
    return out


class ContactForceCost(gymnasium.Wrapper):
    """Subtract a bounded cost on the step's peak contact force from the reward (see the module docstring)."""

    def __init__(self, env: gymnasium.Env, threshold: float, scale: float, weight: float) -> None:
        super().__init__(env)
        self.threshold, self.scale, self.weight = float(threshold), float(scale), float(weight)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        force = float(self.env.unwrapped.sim.step_peak_force)
        cost = self.weight * min(1.0, max(0.0, force - self.threshold) / self.scale)
        info["reward_contact_force"] = cost
        return obs, float(reward) - cost, terminated, truncated, info
