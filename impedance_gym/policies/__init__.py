"""Scripted reference policies (thesis chapter 4): ``make_policy(name, env)``.

Each task registers its policies (``register_task(..., policies=...)``): a ``stationary-goal`` policy (x_d
placed once at the task's end pose, thesis trial 1) and a ``moving-goal`` policy (the thesis's moving
desired pose); ButtonPress-v0 adds ``stationary-goal-beyond`` (thesis §5.2.1 trials 2-3: x_d 5 cm beyond the
end of travel, retracted on reaching it), outside :data:`POLICY_NAMES`, the names every task has. They read
only the observation and the robot's own commanded torques
(``info["max_torque_ratio"]``), never the environment's stiffness, and notice a new episode by themselves.
"""

from __future__ import annotations

from impedance_gym.policies.base import ScriptedPolicy

POLICY_NAMES = ("moving-goal", "stationary-goal")


def make_policy(name: str, env) -> ScriptedPolicy:
    """The scripted policy ``name`` for ``env`` (a Gymnasium env of this package, wrapped or not)."""
    from impedance_gym.registration import task_entry

    table = task_entry(env).policy_table()
    if name not in table:
        raise ValueError(f"policy must be one of {tuple(table)}, got {name!r}")
    policy = table[name](env)
    policy.reset()
    return policy


__all__ = ["POLICY_NAMES", "ScriptedPolicy", "make_policy"]
