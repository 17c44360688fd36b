"""Sweep parameters, the grid, the plan and its seeds: `--param` groups -> ParamSpec -> SweepTask."""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from impedance_gym.evaluation.checks import MAX_EPISODES, MAX_VALUES, check_count
from impedance_gym.evaluation.episodes import InvalidConfigError, make_env_and_policy

BACKENDS = ("local", "ray")
DEFAULT_POLICIES = ("moving-goal", "stationary-goal")
# result columns, in table order; swept parameters go after "policy", task metrics before "error"
LEADING_COLUMNS = ("env_id", "policy")
METRIC_COLUMNS = ("episode", "seed", "is_success", "time_to_success", "steps", "peak_force", "max_torque_ratio",
                  "energy", "torque_saturated", "unstable", "return", "env_stiffness")  # fmt: skip
RESERVED = frozenset({*LEADING_COLUMNS, *METRIC_COLUMNS, "error", "key", "max_episode_steps"})


# -- parameters and the grid --------------------------------------------------------------------------
@dataclass(frozen=True)
class ParamSpec:
    """One swept env kwarg and its values; ``log`` plots it on a log axis (and spaced the range)."""

    name: str
    values: tuple[Any, ...]
    log: bool = False

    def __post_init__(self) -> None:
        if not self.name or not self.name.isidentifier():
            raise InvalidConfigError(f"parameter name must be an env kwarg such as 'stiffness', got {self.name!r}")
        if self.name in RESERVED:
            raise InvalidConfigError(f"parameter name {self.name!r} clashes with a result column")
        if not self.values:
            raise InvalidConfigError(f"parameter {self.name!r} has no values")
        if len(self.values) > MAX_VALUES:
            raise InvalidConfigError(f"parameter {self.name!r} has {len(self.values):,} values, at most {MAX_VALUES:,}")
        kinds = {_value_kind(v) for v in self.values} - {"null"}
        if len(kinds) > 1:
            raise InvalidConfigError(f"parameter {self.name!r} mixes {' and '.join(sorted(kinds))} in "
                                     f"{list(self.values)}: its table column needs one kind of value")  # fmt: skip
        if len({_canonical_json(_canonical(v)) for v in self.values}) != len(self.values):
            raise InvalidConfigError(f"parameter {self.name!r} has repeated values: {list(self.values)}")
        if self.log and not all(_is_number(v) and v > 0 for v in self.values):
            raise InvalidConfigError(f"--log needs positive numbers, {self.name!r} has {list(self.values)}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _value_kind(value: Any) -> str:
    """What a value becomes in the results table: a number, a flag, or text (words; lists as JSON text)."""
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return "flags"
    if _is_number(value):
        return "numbers"
    return "words or lists"


def _split_top_level(text: str) -> list[str]:
    """Split on commas outside brackets: '0,[0.01,0.01,0],2' -> ['0', '[0.01,0.01,0]', '2']."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_values(text: str) -> list[Any]:
    """``'50,100,2e2'`` -> ``[50, 100, 200.0]``; JSON lists (``[0.01,0.01,0]``) and bare words are kept.

    Numbers parse as JSON (``20`` is an int, ``20.0`` a float); ``true``/``false``/``null`` likewise; any other
    word (``goal_absolute``) is a string.
    """
    if not isinstance(text, str) or not text.strip():
        raise InvalidConfigError(f"--values needs a comma-separated list such as 0,0.05, got {text!r}")
    values = []
    for part in _split_top_level(text):
        if not part:
            raise InvalidConfigError(f"--values has an empty entry: {text!r}")
        try:
            value = json.loads(part.replace("(", "[").replace(")", "]"))
        except json.JSONDecodeError:
            if part[0] in "[{\"'" or part[0].isdigit() or part[0] in "+-.":
                raise InvalidConfigError(f"--values entry {part!r} is not a number, list or word") from None
            value = part
        if isinstance(value, float) and not math.isfinite(value):
            raise InvalidConfigError(f"--values entry {part!r} is not finite")
        values.append(value)
    return values


def value_range(low: float, high: float, num: int, log: bool = False) -> list[float]:
    """``num`` values from ``low`` to ``high`` (both included), evenly or (``log``) geometrically spaced."""
    low, high = float(low), float(high)
    num = check_count(num, "--num", MAX_VALUES)
    if not (math.isfinite(low) and math.isfinite(high)):
        raise InvalidConfigError(f"--range needs finite numbers, got {low} {high}")
    if num > 1 and low == high:
        raise InvalidConfigError(f"--range {low:g} {high:g} with --num {num} repeats one value")
    if log:
        if low <= 0 or high <= 0:
            raise InvalidConfigError(f"--log needs a positive --range, got {low:g} {high:g}")
        values = np.geomspace(low, high, num)
    else:
        values = np.linspace(low, high, num)
    out = [float(v) for v in values]
    out[0] = low
    if num > 1:
        out[-1] = high
    return out


def _number(text: Any, what: str, kind: type) -> Any:
    try:
        return kind(text)
    except (TypeError, ValueError):
        raise InvalidConfigError(f"{what} needs {'an integer' if kind is int else 'a number'}, got {text!r}") from None


def specs_from_tokens(tokens: Sequence[tuple[str, Any]]) -> list[ParamSpec]:
    """The CLI's ``--param NAME (--values V,... | --range LOW HIGH --num N) [--log]`` groups, in command-line
    order, as ``(option, value)`` tokens (``("param", "stiffness")``, ``("range", 50.0)``, ...) -> ParamSpecs."""
    groups: list[dict[str, Any]] = []
    flat = []
    for token in tokens or ():  # argparse appends --range's two (option, value) pairs as one list
        flat.extend(token if isinstance(token, list) else [token])
    for option, value in flat:
        if option == "param":
            groups.append({"name": value, "range": []})
            continue
        if not groups:
            raise InvalidConfigError(f"--{option} must follow the --param it belongs to")
        group = groups[-1]
        if option == "range":
            group["range"].append(_number(value, f"--param {group['name']}: --range", float))
        elif option == "num" and "num" not in group:
            group["num"] = _number(value, f"--param {group['name']}: --num", int)
        elif option in group:
            raise InvalidConfigError(f"--{option} given twice for --param {group['name']}")
        else:
            group[option] = value
    if not groups:
        raise InvalidConfigError("give at least one --param NAME with --values V1,V2,... or --range LOW HIGH --num N")
    specs = []
    for g in groups:
        name, has_range = g["name"], bool(g["range"])
        if "values" in g and (has_range or "num" in g):
            raise InvalidConfigError(f"--param {name}: give either --values or --range/--num, not both")
        if "values" in g:
            values = parse_values(g["values"])
        elif has_range:
            if len(g["range"]) != 2:
                raise InvalidConfigError(f"--param {name}: --range given twice")
            if "num" not in g:
                raise InvalidConfigError(f"--param {name}: --range needs --num N")
            values = value_range(g["range"][0], g["range"][1], g["num"], bool(g.get("log")))
        elif "num" in g:
            raise InvalidConfigError(f"--param {name}: --num needs --range LOW HIGH")
        else:
            raise InvalidConfigError(f"--param {name} needs --values V1,V2,... or --range LOW HIGH --num N")
        specs.append(ParamSpec(name, tuple(values), log=bool(g.get("log"))))
    return specs


def expand_grid(params: Sequence[ParamSpec]) -> list[dict[str, Any]]:
    """The cartesian product of the parameters' values, first parameter slowest: a list of kwargs dicts."""
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise InvalidConfigError(f"a parameter is swept twice: {names}")
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(p.values for p in params))]


def _canonical(value: Any) -> Any:
    """JSON-ready form used in keys and seeds: every number a float (so 50 and 50.0 are one point)."""
    if _is_number(value):
        return float(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_canonical(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    return value


def _canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def episode_seed(seed: int, env_id: str, policy: str, params: dict[str, Any], episode: int) -> int:
    """The 32-bit reset seed of one row: sha256 of (seed, env_id, policy, sorted params, episode)."""
    canon = sorted((k, _canonical(v)) for k, v in params.items())
    digest = hashlib.sha256(_canonical_json([int(seed), env_id, policy, canon, int(episode)]).encode()).digest()
    return int.from_bytes(digest[:4], "big")


@dataclass(frozen=True)
class SweepTask:
    """One episode of a sweep (picklable: it travels to the worker)."""

    env_id: str
    policy: str
    params: dict[str, Any]
    episode: int
    seed: int
    key: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None

    def make_kwargs(self) -> dict[str, Any]:
        kwargs = {**self.env_kwargs, **{k: (tuple(v) if isinstance(v, list) else v) for k, v in self.params.items()}}
        if self.max_episode_steps is not None:
            kwargs["max_episode_steps"] = int(self.max_episode_steps)
        return kwargs


@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """A hash of the package's code and scenes (every ``.py`` of ``impedance_gym`` and every MJCF file):
    a sweep resumed after *any* change of them (not only of the version number) runs its rows again."""
    import hashlib

    from impedance_gym.robot import assets_dir

    package = Path(__file__).resolve().parents[2]
    digest = hashlib.sha256()
    for path in sorted([*package.rglob("*.py"), *assets_dir().glob("*.xml")]):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def code_identity(kwargs: dict[str, Any]) -> dict[str, str]:
    """What else decides a row's numbers, part of its journal key: the package version, a fingerprint of its
    source (:func:`source_fingerprint`) and the controller backend (the ``controller_backend`` kwarg, else the
    default: numba where installed, numpy otherwise). Tasks defined outside the package are not covered."""
    from impedance_gym import __version__
    from impedance_gym.jit import HAVE_NUMBA

    backend = kwargs.get("controller_backend") or ("numba" if HAVE_NUMBA else "numpy")
    return {"version": __version__, "source": source_fingerprint(), "controller_backend": str(backend)}


def plan_sweep(
    env_id: str,
    params: Sequence[ParamSpec],
    policies: Sequence[str] = DEFAULT_POLICIES,
    episodes: int = 10,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    max_episode_steps: int | None = None,
) -> list[SweepTask]:
    """Every episode of the sweep, in table order (parameter point, then policy, then episode)."""
    episodes = check_count(episodes, "episodes", MAX_EPISODES)
    seed = check_count(seed, "seed", 2**63 - 1, low=0)
    if max_episode_steps is not None:
        max_episode_steps = check_count(max_episode_steps, "max_episode_steps", 10**9)
    if not policies or len(set(policies)) != len(policies):
        raise InvalidConfigError(f"policies must be a non-empty list without repeats, got {list(policies)}")
    rows = math.prod(len(p.values) for p in params) * len(policies) * episodes  # before anything is built
    if rows > MAX_EPISODES:
        raise InvalidConfigError(f"the sweep plans {rows:,} episodes (points x policies x episodes), at most "
                                 f"{MAX_EPISODES:,}: split it over several --out folders")  # fmt: skip
    env_kwargs = dict(env_kwargs or {})
    clash = sorted(set(env_kwargs) & {p.name for p in params})
    if clash:
        raise InvalidConfigError(f"{clash} are both swept and fixed in env kwargs")
    tasks = []
    fixed = _canonical({k: _canonical(v) for k, v in env_kwargs.items()})
    for point in expand_grid(params):
        code = code_identity({**env_kwargs, **point})
        for policy in policies:
            for i in range(int(episodes)):
                s = episode_seed(seed, env_id, policy, point, i)
                canon = sorted((k, _canonical(v)) for k, v in point.items())
                key = _canonical_json([env_id, policy, canon, i, int(seed), fixed, max_episode_steps, code])
                tasks.append(SweepTask(env_id, policy, dict(point), i, s, key, env_kwargs, max_episode_steps))
    return tasks


def validate_sweep(
    env_id: str,
    params: Sequence[ParamSpec],
    policies: Sequence[str] = DEFAULT_POLICIES,
    env_kwargs: dict[str, Any] | None = None,
    max_episode_steps: int | None = None,
) -> None:
    """Make the env at every grid point (and each policy once) so bad ids, kwargs or values fail before running.

    Raises :class:`InvalidConfigError` naming the point and the env's reason (which names the kwarg).
    """
    from impedance_gym.policies import POLICY_NAMES
    from impedance_gym.registration import task_entry

    try:  # the task's own scripts (every task has the shared two; some add variants, e.g. stationary-goal-once)
        known = tuple(dict.fromkeys((*POLICY_NAMES, *task_entry(env_id).policy_table())))
    except ValueError:  # not an impedance-gym id: the env check below names the reason
        known = POLICY_NAMES
    bad = [p for p in policies if p not in known]
    if bad or not policies:
        raise InvalidConfigError(f"policies must be among {known}, got {list(policies)}")
    points = expand_grid(params)
    for j, point in enumerate(points):
        task = SweepTask(env_id, policies[0], point, 0, 0, "", dict(env_kwargs or {}), max_episode_steps)
        for policy in policies if j == 0 else policies[:1]:
            try:
                env, _ = make_env_and_policy(env_id, policy, task.make_kwargs())
            except InvalidConfigError as exc:
                where = ", ".join(f"{k}={v!r}" for k, v in point.items())
                raise InvalidConfigError(f"{exc} (at sweep point {where})" if where else str(exc)) from None
            env.close()
