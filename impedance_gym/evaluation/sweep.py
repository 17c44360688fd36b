"""Parameter sweeps: run scripted policies over a grid of env kwargs, in parallel, resumably.

impedance-gym sweep ButtonPress-v0 --param stiffness --range 50 1600 --num 6 --log \
    --param ft_noise_std --values 0,0.05 --policies moving-goal,stationary-goal --episodes 20 --out sweep_out

API: :func:`parse_values`, :func:`value_range`, :class:`ParamSpec`, :func:`expand_grid`, :func:`episode_seed`,
:func:`specs_from_tokens` (the CLI's ``--param`` groups), :func:`plan_sweep` (a list of :class:`SweepTask`),
:func:`validate_sweep`, :func:`run_sweep` (returns a :class:`SweepResult`), :func:`run_sweep_episode` (one row),
:func:`build_results`, :func:`summarize_sweep`, :func:`wilson_interval`, :func:`format_summary`,
:func:`write_outputs`, :class:`Journal`, :func:`atomic_write`.

Every env kwarg the task validates can be swept (``stiffness``, ``damping``, ``ft_noise_std``, ``joint_noise_std``,
``friction``, ``door_pos_range``, ...): values are numbers, ``[x,y,z]`` lists or words, and every grid point is
built once (env made and closed) before any episode runs, so a bad value fails at once with the env's message.
Ctrl-C stops the sweep at once (the episodes in flight are dropped, the journal keeps the rest); a folder is
locked (``.sweep.lock``) while a sweep writes it. Parallelism: ``--backend local`` is a ``spawn`` process pool
(``--workers``, default ``os.cpu_count()``), one fresh env per episode; a worker process that dies (segfault,
OOM kill) is replaced, the episodes it may have held are re-run one by one and the one that kills its worker
again gets an error row.

Outputs (in ``out_dir``)
------------------------
* ``journal.jsonl``: append-only, one JSON row per finished episode, flushed and fsynced as each episode
  finishes (written by the driving process only). A killed sweep loses at most the episodes in flight; a
  re-run of the same command skips every row already in the journal (rows are identified by a key over
  env id, policy, parameter point, episode index, base seed, fixed env kwargs and the step cap). A torn last
  line (a kill mid-write) is ignored.
* ``results.parquet``: one row per episode of the planned sweep, rebuilt from the journal at the end:
  ``env_id``, ``policy``, one column per swept parameter, ``episode``, ``seed``, ``is_success``,
  ``time_to_success`` (s, simulated; NaN if never), ``steps`` (episode length), ``peak_force`` (N),
  ``max_torque_ratio`` (max |tau_i|/limit_i before saturation), ``energy`` (J, below), ``torque_saturated``,
  ``unstable``, ``return``, ``env_stiffness``, the task's scalar ``info`` entries at the last step
  (ButtonPress-v0: ``button_travel``, ``button_max_travel`` (m), ``pressed``; KnobTurn-v0: ``knob_angle``,
  ``knob_max_angle`` (rad), ``grasped``; DoorOpen-v0: ``door_angle``, ``door_max_angle`` (rad),
  ``arc_deviation``, ``arc_deviation_max`` (m), ``hinge_torque`` (N m), ``target_angle``, ``grasped``),
  ``hinge_torque_max`` (max |hinge_torque| over the env steps, DoorOpen-v0) and ``error`` (None, or
  ``"ExceptionType: message"`` when the episode raised or its worker process died; the metrics are then NaN).
* ``summary.csv``: per parameter point x policy: ``episodes`` (without errors), ``successes``,
  ``success_rate`` with its 95 % Wilson interval (``ci_low``, ``ci_high``), ``mean_peak_force``,
  ``max_peak_force``, ``max_torque_ratio``, ``mean_energy``, ``mean_time_to_success``, ``errors``.
* ``success_vs_<param>.png`` for every swept parameter: success rate with its 95 % interval vs the
  parameter (one curve per policy, and per value of the other parameters when there are few), log x for a
  ``log`` parameter; a second panel with the mean peak force.

Every file is written to a temporary file in ``out_dir`` and moved into place with ``os.replace``: a reader
never sees a truncated file.

Energy
------
``energy`` is the absolute mechanical work of the seven arm joint motors over the episode,
``E = sum_k sum_i |tau_i,k * qd_i,k| * dt`` (J), with ``tau_k`` the joint torques applied at env step k
(``info["joint_torque"]``, as applied at the step's last physics step), ``qd_k`` the true joint velocities
at the end of that step and ``dt`` the env step (0.02 s). Positive and negative work both count (motors
do not recover energy), and no work is moved from one joint to another. Non-finite steps (unstable
physics) are skipped.

Seeds
-----
Episode seeds are ``sha256(json([seed, env_id, policy, sorted params, episode]))`` truncated to 32 bits,
so a row's seed depends only on the command line and the row, never on the worker count, the backend or the
order in which episodes finish: the same command gives the same table. Each episode runs in a fresh env.

Running a large sweep on a Ray cluster
--------------------------------------
Install the package with its Ray extra on every node (``pip install 'impedance-gym[ray,cli]'``, same
version everywhere), then start the cluster::

    # on the head node
    ray start --head --port=6379
    # on every other node (the address ray start --head printed)
    ray start --address=HEAD_IP:6379

and run the sweep from any node of the cluster (the head, usually)::

    impedance-gym sweep DoorOpen-v0 --param stiffness --range 2 20 --num 10 --log \
        --param friction --values 0,0.5,1 --episodes 100 --out door_sweep \
        --backend ray --ray-address auto

``--ray-address auto`` connects to the cluster this node belongs to (or pass ``HEAD_IP:6379``); without
``--ray-address`` the sweep starts a private local Ray instance with ``--workers`` CPUs. With a cluster,
``--workers`` (default: the cluster's CPU count) bounds the episodes in flight; each episode takes one CPU.
The driver writes ``--out`` on its own disk; episodes give the same rows as with ``--backend local``. An
interrupted run (Ctrl-C, a lost driver) resumes from ``--out/journal.jsonl`` when the same command is run
again; ``ray stop`` on each node shuts the cluster down.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from impedance_gym.evaluation.episodes import InvalidConfigError, make_env_and_policy, run_episode

BACKENDS = ("local", "ray")
DEFAULT_POLICIES = ("moving-goal", "stationary-goal")
JOURNAL = "journal.jsonl"
RESULTS = "results.parquet"
SUMMARY = "summary.csv"
Z_95 = 1.959963984540054
# result columns, in table order; swept parameters go after "policy", task metrics before "error"
LEADING_COLUMNS = ("env_id", "policy")
METRIC_COLUMNS = ("episode", "seed", "is_success", "time_to_success", "steps", "peak_force", "max_torque_ratio",
                  "energy", "torque_saturated", "unstable", "return", "env_stiffness")  # fmt: skip
RESERVED = frozenset({*LEADING_COLUMNS, *METRIC_COLUMNS, "error", "key", "hinge_torque_max", "max_episode_steps"})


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
        if len({_canonical_json(_canonical(v)) for v in self.values}) != len(self.values):
            raise InvalidConfigError(f"parameter {self.name!r} has repeated values: {list(self.values)}")
        if self.log and not all(_is_number(v) and v > 0 for v in self.values):
            raise InvalidConfigError(f"--log needs positive numbers, {self.name!r} has {list(self.values)}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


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
    low, high, num = float(low), float(high), int(num)
    if num < 1:
        raise InvalidConfigError(f"--num must be >= 1, got {num}")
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
    if int(episodes) < 1:
        raise InvalidConfigError(f"episodes must be >= 1, got {episodes!r}")
    if max_episode_steps is not None and int(max_episode_steps) < 1:
        raise InvalidConfigError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
    if not policies or len(set(policies)) != len(policies):
        raise InvalidConfigError(f"policies must be a non-empty list without repeats, got {list(policies)}")
    env_kwargs = dict(env_kwargs or {})
    clash = sorted(set(env_kwargs) & {p.name for p in params})
    if clash:
        raise InvalidConfigError(f"{clash} are both swept and fixed in env kwargs")
    tasks = []
    fixed = _canonical({k: _canonical(v) for k, v in env_kwargs.items()})
    for point in expand_grid(params):
        for policy in policies:
            for i in range(int(episodes)):
                s = episode_seed(seed, env_id, policy, point, i)
                canon = sorted((k, _canonical(v)) for k, v in point.items())
                key = _canonical_json([env_id, policy, canon, i, int(seed), fixed, max_episode_steps])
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

    bad = [p for p in policies if p not in POLICY_NAMES]
    if bad or not policies:
        raise InvalidConfigError(f"policies must be among {POLICY_NAMES}, got {list(policies)}")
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


# -- one episode (runs in a worker) ---------------------------------------------------------------------
class _EpisodeMetrics(gymnasium.Wrapper):
    """Accumulates the sweep's extra metrics (energy, task info) while run_episode drives the env."""

    def reset(self, **kwargs):
        self.energy = 0.0
        self.task: dict[str, Any] = {}
        self.maxima: dict[str, float] = {}
        return super().reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        u = self.env.unwrapped
        tau = np.asarray(info.get("joint_torque", ()), dtype=float)
        qd = np.asarray(u.data.qvel[u.sim.arm.dof], dtype=float)
        power = float(np.sum(np.abs(tau * qd))) if tau.shape == qd.shape else math.nan
        if math.isfinite(power):
            self.energy += power * float(u.dt)
        for key, value in info.items():
            if key.startswith("reward_") or key in _SKIP_INFO:
                continue
            if isinstance(value, (bool, np.bool_)):
                self.task[key] = bool(value)
            elif _is_number(value) and math.isfinite(float(value)):
                self.task[key] = float(value)
                if key in u.task.track_abs_max:
                    self.maxima[f"{key}_max"] = max(self.maxima.get(f"{key}_max", 0.0), abs(float(value)))
        return obs, reward, terminated, truncated, info


_SKIP_INFO = frozenset({"peak_force", "max_torque_ratio", "episode_max_torque_ratio", "torque_saturated", "time",
                        "is_success", "unstable", "env_stiffness"})  # fmt: skip


def _column_value(value: Any) -> Any:
    """Param values as table cells: numbers and words as they are, lists as JSON text."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return _canonical_json(_canonical(value))
    return value


def run_sweep_episode(task: SweepTask) -> dict[str, Any]:
    """Run one planned episode in a fresh env; returns its row (never raises: a failure fills ``error``)."""
    row: dict[str, Any] = {"key": task.key, "env_id": task.env_id, "policy": task.policy,
                           **{k: _column_value(v) for k, v in task.params.items()},
                           "episode": task.episode, "seed": task.seed}  # fmt: skip
    env = None
    try:
        env, policy = make_env_and_policy(task.env_id, task.policy, task.make_kwargs())
        wrapped = _EpisodeMetrics(env)
        result = run_episode(wrapped, policy, task.seed)
        row.update({
            "is_success": bool(result.is_success), "time_to_success": result.time_to_success,
            "steps": int(result.steps), "peak_force": float(result.peak_force),
            "max_torque_ratio": float(result.max_torque_ratio), "energy": float(wrapped.energy),
            "torque_saturated": bool(result.torque_saturated), "unstable": bool(result.unstable),
            "return": float(result.episode_return), "env_stiffness": result.env_stiffness,
            **wrapped.task, **wrapped.maxima, "error": None,
        })  # fmt: skip
    except Exception as exc:  # noqa: BLE001 -- one bad episode must not stop the sweep
        row["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        if env is not None:
            try:
                env.close()
            except Exception:  # noqa: BLE001
                pass
    return row


def _call(fn: Callable[[SweepTask], dict[str, Any]], task: SweepTask) -> dict[str, Any]:
    try:
        row = dict(fn(task))
    except Exception as exc:  # noqa: BLE001 -- a custom episode_fn that raises
        return _error_row(task, f"{type(exc).__name__}: {exc}")
    row["key"] = task.key
    return row


def _error_row(task: SweepTask, error: str) -> dict[str, Any]:
    return {"key": task.key, "env_id": task.env_id, "policy": task.policy,
            **{k: _column_value(v) for k, v in task.params.items()}, "episode": task.episode, "seed": task.seed,
            "error": error}  # fmt: skip


def _worker_init() -> None:
    # Ctrl-C goes to the whole process group: the driver handles it, the workers finish or get cancelled
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import impedance_gym  # noqa: F401  (registers the ids, loads the compiled kernels once per worker)


# -- journal and atomic files -----------------------------------------------------------------------------
class Journal:
    """Append-only JSON-lines file of finished rows; each append is flushed and fsynced."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._fh = None

    def read(self) -> dict[str, dict[str, Any]]:
        """Finished rows by key (the last one wins); a torn or corrupt line is skipped."""
        rows: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return rows
        with self.path.open("rb") as fh:
            for line in fh:
                try:
                    row = json.loads(line)
                except (json.JSONDecodeError, UnicodeDecodeError):
                    continue
                if isinstance(row, dict) and isinstance(row.get("key"), str):
                    rows[row["key"]] = row
        return rows

    def append(self, row: dict[str, Any]) -> None:
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            torn = self.path.exists() and self.path.stat().st_size > 0 and not self._ends_with_newline()
            self._fh = self.path.open("ab")
            if torn:  # a kill mid-write left half a line: end it so the next row starts on its own line
                self._fh.write(b"\n")
        self._fh.write((json.dumps(row, default=_json_default, allow_nan=True) + "\n").encode())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """``write(tmp)`` to a temporary file next to ``path``, fsync it, then ``os.replace`` it onto ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


# -- running ------------------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """What :func:`run_sweep` did: the tables, the files, and how many episodes ran now vs were resumed."""

    results: Any  # pandas.DataFrame, one row per planned episode
    summary: Any  # pandas.DataFrame, one row per parameter point x policy
    param_names: list[str]
    executed: int
    skipped: int
    errors: int
    files: dict[str, Path]


def _run_local(todo, workers, episode_fn, on_row, progress_bar) -> None:
    """Process pool (spawn), at most ~2 x workers episodes in flight. If a worker process dies, the pool is
    rebuilt and the episodes that were in flight re-run one at a time; the one that kills its worker again
    gets an error row."""
    ctx = multiprocessing.get_context("spawn")
    queue = list(reversed(todo))
    suspects: list[SweepTask] = []
    window = max(1, 2 * workers)

    while queue or suspects:
        isolating = bool(suspects)
        pool = cf.ProcessPoolExecutor(max_workers=1 if isolating else workers, mp_context=ctx,
                                      initializer=_worker_init)  # fmt: skip
        inflight: dict[cf.Future, SweepTask] = {}
        try:
            broken = False
            while not broken and (queue or suspects or inflight):
                source = suspects if isolating else queue
                limit = 1 if isolating else window
                while source and len(inflight) < limit:
                    task = source.pop()
                    try:
                        fut = pool.submit(_call, episode_fn, task)
                    except BrokenProcessPool:  # the pool broke before this one started: it is not a suspect
                        source.append(task)
                        broken = True
                        break
                    inflight[fut] = task
                if not inflight:
                    break
                done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
                if broken:  # the pool broke while submitting: wait for all in flight to resolve
                    done, _ = cf.wait(inflight)
                for fut in done:
                    task = inflight.pop(fut)
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        if isolating:
                            on_row(_error_row(task, "WorkerCrashed: the worker process died running this episode"))
                        else:
                            suspects.append(task)
                        continue
                    except Exception as exc:  # noqa: BLE001 -- e.g. a row that does not pickle
                        row = _error_row(task, f"{type(exc).__name__}: {exc}")
                    on_row(row)
                    progress_bar.update(1)
                if broken:  # every other episode in flight is a suspect too
                    for fut, task in inflight.items():
                        if fut.done() and not fut.exception():
                            on_row(fut.result())
                            progress_bar.update(1)
                        else:
                            suspects.append(task)
                    inflight.clear()
                    if isolating:
                        progress_bar.update(1)
                if isolating and not suspects:
                    break
        except BaseException:  # Ctrl-C: the episodes in flight are lost, the journal has the rest
            processes = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
            raise
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(todo, workers, episode_fn, on_row, progress_bar, ray_address) -> None:
    import ray

    started = False
    if not ray.is_initialized():
        if ray_address:
            ray.init(address=ray_address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        if ray_address and workers is None:
            workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_retries=1)(_call)
        queue = list(reversed(todo))
        window = max(1, 2 * int(workers or 1))
        inflight: dict[Any, SweepTask] = {}
        try:
            while queue or inflight:
                while queue and len(inflight) < window:
                    task = queue.pop()
                    inflight[remote.remote(episode_fn, task)] = task
                done, _ = ray.wait(list(inflight), num_returns=1)
                for ref in done:
                    task = inflight.pop(ref)
                    try:
                        row = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 -- a worker crash, an OOM kill
                        row = _error_row(task, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
                    on_row(row)
                    progress_bar.update(1)
        except BaseException:
            for ref in inflight:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


def run_sweep(
    env_id: str,
    params: Sequence[ParamSpec],
    out_dir: str | os.PathLike,
    policies: Sequence[str] = DEFAULT_POLICIES,
    episodes: int = 10,
    seed: int = 0,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    max_episode_steps: int | None = None,
    progress: bool = True,
    retry_errors: bool = False,
    plot: bool = True,
    validate: bool = True,
    episode_fn: Callable[[SweepTask], dict[str, Any]] = run_sweep_episode,
) -> SweepResult:
    """Run (or resume) a sweep and write ``results.parquet``, ``summary.csv`` and the plots to ``out_dir``.

    ``workers`` defaults to ``os.cpu_count()`` (local) or, with ``ray_address``, the cluster's CPUs.
    Rows already in ``out_dir/journal.jsonl`` are not run again (error rows neither, unless
    ``retry_errors``). ``max_episode_steps`` caps every episode (``gymnasium.make(..., max_episode_steps=)``).
    ``episode_fn`` (picklable, module level) replaces :func:`run_sweep_episode`, e.g. to inject failures.
    Invalid settings raise :class:`InvalidConfigError` before any episode runs, as does a second sweep
    started on an ``out_dir`` that a running sweep holds (``out_dir/.sweep.lock``).
    """
    if backend not in BACKENDS:
        raise InvalidConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if workers is not None and int(workers) < 1:
        raise InvalidConfigError(f"workers must be >= 1, got {workers!r}")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise InvalidConfigError("the ray backend needs ray: pip install 'impedance-gym[ray]'") from None
    params = list(params)
    policies = list(policies)
    tasks = plan_sweep(env_id, params, policies, episodes, seed, env_kwargs, max_episode_steps)
    if validate:
        validate_sweep(env_id, params, policies, env_kwargs, max_episode_steps)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = _lock_dir(out)
    try:
        return _run_locked(env_id, params, policies, tasks, out, workers, backend, ray_address, progress, retry_errors,
                           plot, episode_fn)  # fmt: skip
    finally:
        lock.close()


def _lock_dir(out: Path):
    """An exclusive lock on ``out`` (POSIX): two sweeps writing one journal would interleave their rows."""
    fh = (out / ".sweep.lock").open("a")
    try:
        import fcntl
    except ImportError:  # Windows: no lock
        return fh
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise InvalidConfigError(f"another sweep is running in {out} (it holds {out / '.sweep.lock'})") from None
    return fh


def _run_locked(env_id, params, policies, tasks, out, workers, backend, ray_address, progress, retry_errors, plot,
                episode_fn) -> SweepResult:  # fmt: skip
    from tqdm.auto import tqdm

    journal = Journal(out / JOURNAL)
    finished = journal.read()
    todo = [t for t in tasks if t.key not in finished or (retry_errors and finished[t.key].get("error"))]
    if workers is None and not (backend == "ray" and ray_address):
        workers = os.cpu_count() or 1
    executed = 0

    def on_row(row: dict[str, Any]) -> None:
        nonlocal executed
        journal.append(row)
        finished[row["key"]] = row
        executed += 1

    bar = tqdm(total=len(todo), desc=f"sweep {env_id}", unit="ep", disable=None if progress else True,
               leave=False)  # fmt: skip
    try:
        if todo:
            if backend == "local":
                _run_local(todo, int(workers), episode_fn, on_row, bar)
            else:
                _run_ray(todo, workers, episode_fn, on_row, bar, ray_address)
    finally:
        bar.close()
        journal.close()
    results = build_results([finished[t.key] for t in tasks], [p.name for p in params])
    summary = summarize_sweep(results, [p.name for p in params])
    summary.attrs["env_id"] = env_id
    files = write_outputs(out, results, summary, params, plot=plot)
    return SweepResult(results=results, summary=summary, param_names=[p.name for p in params],
                       executed=executed, skipped=len(tasks) - len(todo),
                       errors=int(results["error"].notna().sum()), files=files)  # fmt: skip


# -- tables -------------------------------------------------------------------------------------------------
def build_results(rows: Iterable[dict[str, Any]], param_names: Sequence[str]):
    """The results table, in plan order, with a fixed column order (task metrics after the common ones)."""
    import pandas as pd

    df = pd.DataFrame([{k: v for k, v in r.items() if k != "key"} for r in rows])
    for col in (*LEADING_COLUMNS, *param_names, *METRIC_COLUMNS, "error"):
        if col not in df.columns:
            df[col] = None
    fixed = [*LEADING_COLUMNS, *param_names, *METRIC_COLUMNS]
    task_cols = sorted(c for c in df.columns if c not in fixed and c != "error")
    df = df[[*fixed, *task_cols, "error"]]
    for col in ("time_to_success", "peak_force", "max_torque_ratio", "energy", "return", "env_stiffness"):
        df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    for col in task_cols:  # flags stay nullable booleans and numbers floats, with or without error rows
        present = df[col].dropna()
        if len(present) and all(isinstance(v, (bool, np.bool_)) for v in present):
            df[col] = df[col].astype("boolean")
        elif all(_is_number(v) for v in present):
            df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    for col in ("episode", "seed", "steps"):
        df[col] = pd.to_numeric(df[col], errors="coerce").astype("Int64")
    for col in ("is_success", "torque_saturated", "unstable"):
        df[col] = df[col].astype("boolean")
    df["error"] = df["error"].astype(object).where(df["error"].notna(), None)
    return df.reset_index(drop=True)


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default); (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize_sweep(results, param_names: Sequence[str]):
    """Per parameter point x policy (in table order): episodes, success rate and its Wilson 95 % interval,
    peak force (mean, max), max torque ratio, mean energy, mean time to success, errors."""
    import pandas as pd

    keys = [*param_names, "policy"]
    rows = []
    for group_key, g in results.groupby(keys, sort=False, dropna=False):
        group_key = group_key if isinstance(group_key, tuple) else (group_key,)
        ok = g[g["error"].isna()]
        n = len(ok)
        k = int(ok["is_success"].fillna(False).astype(bool).sum())
        low, high = wilson_interval(k, n)
        succ = ok[ok["is_success"].fillna(False).astype(bool)]
        rows.append({
            **dict(zip(keys, group_key, strict=True)), "episodes": n, "successes": k,
            "success_rate": k / n if n else math.nan, "ci_low": low if n else math.nan,
            "ci_high": high if n else math.nan,
            "mean_peak_force": ok["peak_force"].mean() if n else math.nan,
            "max_peak_force": ok["peak_force"].max() if n else math.nan,
            "max_torque_ratio": ok["max_torque_ratio"].max() if n else math.nan,
            "mean_energy": ok["energy"].mean() if n else math.nan,
            "mean_time_to_success": succ["time_to_success"].mean() if len(succ) else math.nan,
            "errors": int(len(g) - n),
        })  # fmt: skip
    return pd.DataFrame(rows, columns=[*keys, "episodes", "successes", "success_rate", "ci_low", "ci_high",
                                       "mean_peak_force", "max_peak_force", "max_torque_ratio", "mean_energy",
                                       "mean_time_to_success", "errors"])  # fmt: skip


def _cell(value: Any, spec: str = ".2f") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float):
        return format(value, spec) if spec else f"{value:g}"
    return str(value)


def format_summary(summary, param_names: Sequence[str]) -> str:
    """The summary as a fixed-width text table (what the CLI prints)."""
    headers = [*param_names, "policy", "episodes", "success rate [95% CI]", "peak force mean/max (N)",
               "max torque ratio", "energy (J)", "errors"]  # fmt: skip
    body = []
    for r in summary.to_dict("records"):
        rate = "-" if not r["episodes"] else (f"{100 * r['success_rate']:5.1f} % [{100 * r['ci_low']:.0f}, "
                                             f"{100 * r['ci_high']:.0f}]")  # fmt: skip
        body.append([*(_cell(r[p], "") for p in param_names), r["policy"], str(r["episodes"]), rate,
                     f"{_cell(r['mean_peak_force'])} / {_cell(r['max_peak_force'])}",
                     _cell(r["max_torque_ratio"], ".3f"), _cell(r["mean_energy"]), str(r["errors"])])  # fmt: skip
    widths = [max(len(h), *(len(row[i]) for row in body)) if body else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)),
             "  ".join("-" * w for w in widths)]  # fmt: skip
    lines += ["  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in body]
    return "\n".join(lines)


def write_outputs(out: Path, results, summary, params: Sequence[ParamSpec], plot: bool = True) -> dict[str, Path]:
    """results.parquet, summary.csv and (``plot``) success_vs_<param>.png, each written atomically."""
    files = {
        "results": atomic_write(out / RESULTS, lambda p: results.to_parquet(p, index=False)),
        "summary": atomic_write(out / SUMMARY, lambda p: summary.to_csv(p, index=False)),
    }
    if plot:
        from impedance_gym.evaluation.sweep_plots import success_plot

        for spec in params:
            path = out / f"success_vs_{spec.name}.png"
            files[f"plot_{spec.name}"] = atomic_write(path, lambda p, s=spec: success_plot(summary, params, s, p))
    return files
