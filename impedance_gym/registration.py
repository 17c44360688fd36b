"""The task registry: each task module registers its env id, its scripted policies and its experiments.

``register_task(TaskClass, env_id=..., max_episode_steps=..., policies=..., experiments=...)`` is called
at the bottom of a task module and returns the env class for that id (an :class:`InteractionEnv` that
names the task and carries its docstring). Nothing here names a task: the built-in task modules are the
modules of :mod:`impedance_gym.tasks` (found by :func:`register_envs`); a task outside the package
registers the same way when its module is imported (``gym.make("my_module:MyTask-v0")``).
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium


@dataclass(frozen=True)
class TaskEntry:
    """What the registry knows of one env id."""

    env_id: str
    task_class: type
    env_class: type
    max_episode_steps: int
    policies: str | Mapping[str, type]  # a module path whose POLICIES maps names to classes, or that mapping
    experiments: tuple[Any, ...] = ()

    def policy_table(self) -> Mapping[str, type]:
        if isinstance(self.policies, str):
            return importlib.import_module(self.policies).POLICIES
        return self.policies


_TASKS: dict[str, TaskEntry] = {}


def register_task(task_class: type, *, env_id: str, max_episode_steps: int, policies: str | Mapping[str, type],
                  experiments: tuple[Any, ...] = (), env_name: str | None = None) -> type:  # fmt: skip
    """Register ``task_class`` under ``env_id`` with Gymnasium and the registry; returns its env class.

    Assign the result at module level under ``env_name`` (default: the task class name with ``Task``
    replaced by ``Env``): Gymnasium's entry point and pickling find the class there.
    """
    from impedance_gym.env import InteractionEnv, fill_docstring

    name = env_name or task_class.__name__.removesuffix("Task") + "Env"
    env_class = type(name, (InteractionEnv,), {
        "task_class": task_class, "__doc__": fill_docstring(task_class.__doc__, task_class),
        "__module__": task_class.__module__, "__qualname__": name,
    })  # fmt: skip
    known = _TASKS.get(env_id)
    if known is not None and known.task_class.__qualname__ != task_class.__qualname__:
        raise ValueError(f"{env_id} is already registered for {known.task_class.__qualname__}")
    _TASKS[env_id] = TaskEntry(env_id, task_class, env_class, int(max_episode_steps), policies, tuple(experiments))
    if env_id not in gymnasium.registry:
        gymnasium.register(id=env_id, entry_point=f"{task_class.__module__}:{name}",
                           max_episode_steps=int(max_episode_steps))  # fmt: skip
    return env_class


def register_envs() -> None:
    """Import every built-in task module (each registers itself); calling it again is a no-op."""
    from impedance_gym import tasks

    for info in pkgutil.iter_modules(tasks.__path__):
        if info.name != "base":
            importlib.import_module(f"{tasks.__name__}.{info.name}")


def env_ids() -> tuple[str, ...]:
    """Every registered impedance-gym id (built-in and imported), in registration order."""
    return tuple(_TASKS)


def task_entry(env_or_id: Any) -> TaskEntry:
    """The registry entry of an env (wrapped or not), an env class, or an env id."""
    if isinstance(env_or_id, str):
        env_id = env_or_id.split(":")[-1]
        if env_id not in _TASKS:
            try:
                gymnasium.spec(env_or_id)  # imports the module of a "module:Id"
            except (gymnasium.error.Error, ImportError) as exc:
                raise ValueError(f"unknown environment {env_or_id!r}: {exc}") from None
        if env_id not in _TASKS:
            raise ValueError(f"{env_or_id!r} is not an impedance-gym task (registered: {', '.join(_TASKS)})")
        return _TASKS[env_id]
    cls = env_or_id if isinstance(env_or_id, type) else type(env_or_id.unwrapped)
    task_class = getattr(cls, "task_class", None)
    for entry in _TASKS.values():
        if entry.task_class is task_class:
            return entry
    raise ValueError(f"{cls.__name__} is not an impedance-gym task env")


def experiments() -> dict[str, Any]:
    """Every registered experiment by name (what ``impedance-gym demo --task NAME`` runs)."""
    return {exp.name: exp for entry in _TASKS.values() for exp in entry.experiments}


__all__ = ["TaskEntry", "env_ids", "experiments", "register_envs", "register_task", "task_entry"]
