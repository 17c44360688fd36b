"""The one place where environment ids are registered with Gymnasium."""

from __future__ import annotations

import gymnasium

# id -> (entry point, max_episode_steps)
_SPECS: dict[str, tuple[str, int]] = {
    "ButtonPress-v0": ("impedance_gym.tasks.button:ButtonPressEnv", 300),
    "KnobTurn-v0": ("impedance_gym.tasks.knob:KnobTurnEnv", 400),
    "DoorOpen-v0": ("impedance_gym.tasks.door:DoorOpenEnv", 500),
}
ENV_IDS: tuple[str, ...] = tuple(_SPECS)


def register_envs() -> None:
    """Register every impedance-gym id; calling it again is a no-op (no duplicate-id warning)."""
    for env_id, (entry_point, max_steps) in _SPECS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)
