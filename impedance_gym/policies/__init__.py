"""Scripted reference policies (thesis chapter 4): ``make_policy(name, env)``.

Each task has a ``stationary-goal`` policy (x_d placed once at the task's end pose, thesis trial 1) and a
``moving-goal`` policy (the thesis's moving desired pose). They read only the observation and the robot's
own commanded torques (``info["max_torque_ratio"]``), never the environment's stiffness.
"""

from __future__ import annotations

import importlib

from impedance_gym.policies.base import ScriptedPolicy

POLICY_NAMES = ("moving-goal", "stationary-goal")
# task env class name -> module whose POLICIES dict maps each policy name to its class
POLICY_MODULES = {
    "ButtonPressEnv": "impedance_gym.policies.button",
    "KnobTurnEnv": "impedance_gym.policies.knob",
    "DoorOpenEnv": "impedance_gym.policies.door",
}


def make_policy(name: str, env) -> ScriptedPolicy:
    """The scripted policy ``name`` for ``env`` (a Gymnasium env of this package, wrapped or not)."""
    if name not in POLICY_NAMES:
        raise ValueError(f"policy must be one of {POLICY_NAMES}, got {name!r}")
    for cls in type(env.unwrapped).__mro__:
        if cls.__name__ in POLICY_MODULES:
            table = importlib.import_module(POLICY_MODULES[cls.__name__]).POLICIES
            policy = table[name](env)
            policy.reset()
            return policy
    raise ValueError(f"no scripted policies for {type(env.unwrapped).__name__}")


__all__ = ["POLICY_MODULES", "POLICY_NAMES", "ScriptedPolicy", "make_policy"]
