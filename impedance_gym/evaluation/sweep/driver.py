"""The sweep driver: :func:`run_sweep` checks, plans, locks the folder, resumes from the journal, runs, writes."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impedance_gym.evaluation.checks import (
    MAX_WORKERS,
    check_count,
    check_output_dir,
    check_output_file,
    cpu_count,
    warn,
)
from impedance_gym.evaluation.episodes import InvalidConfigError
from impedance_gym.evaluation.sweep.episode import _error_row, run_sweep_episode
from impedance_gym.evaluation.sweep.executors import _run_local, _run_ray, ray_session
from impedance_gym.evaluation.sweep.grid import (
    BACKENDS,
    DEFAULT_POLICIES,
    ParamSpec,
    SweepTask,
    plan_sweep,
    validate_sweep,
)
from impedance_gym.evaluation.sweep.journal import JOURNAL, Journal, _lock_dir, check_row
from impedance_gym.evaluation.sweep.tables import (
    RESULTS,
    SUMMARY,
    build_results,
    check_table,
    summarize_sweep,
    write_outputs,
)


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

    ``workers`` defaults to the CPUs this process may use (local) or, with ``ray_address``, the cluster's CPUs.
    Rows already in ``out_dir/journal.jsonl`` are not run again (error rows neither, unless
    ``retry_errors``). ``max_episode_steps`` caps every episode (``gymnasium.make(..., max_episode_steps=)``).
    ``episode_fn`` (picklable, module level) replaces :func:`run_sweep_episode`, e.g. to inject failures.
    Invalid settings raise :class:`InvalidConfigError` before any episode runs, as does a second sweep
    started on an ``out_dir`` that a running sweep holds (``out_dir/.sweep.lock``).
    """
    if backend not in BACKENDS:
        raise InvalidConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if workers is not None:
        workers = check_count(workers, "workers", MAX_WORKERS)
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
    out = check_outputs(out_dir, "out_dir")
    check_table([_error_row(t, "") for t in tasks if t.episode == 0], [p.name for p in params])
    if workers is None and not (backend == "ray" and ray_address):
        workers = cpu_count()
    if workers is not None and workers > cpu_count() and not (backend == "ray" and ray_address):
        warn(f"{workers} workers on {cpu_count()} CPUs: the episodes share the CPUs, the sweep is not faster")
    # Ray connects (or starts its private instance) before the folder is touched: a bad address fails first
    with ray_session(workers, ray_address, enabled=backend == "ray") as ray_workers:
        out.mkdir(parents=True, exist_ok=True)
        lock = _lock_dir(out)
        try:
            return _run_locked(env_id, params, tasks, out, ray_workers if backend == "ray" else workers, backend,
                               progress, retry_errors, plot, episode_fn)  # fmt: skip
        finally:
            lock.close()


def check_outputs(out_dir: str | os.PathLike, what: str = "out_dir") -> Path:
    """The output folder can be created and written, and so can the journal and tables already in it."""
    out = check_output_dir(out_dir, what)
    for name in (JOURNAL, RESULTS, SUMMARY):
        if (out / name).exists() or (out / name).is_symlink():
            check_output_file(out / name, f"{what} ({name})")
    return out


def _resumable(journal: Journal, tasks: Sequence[SweepTask]) -> dict[str, dict[str, Any]]:
    """The journal's rows that stand for planned episodes; the others are reported (rows that fail
    :func:`check_row` run again, rows of other sweeps, versions or controller backends are not used)."""
    finished = journal.read()
    planned = {t.key for t in tasks}
    rejected = []
    for task in tasks:
        row = finished.get(task.key)
        if row is not None:
            problem = check_row(row, task)
            if problem:
                rejected.append(f"line {journal.lines[task.key]}: {problem}")
                del finished[task.key]
    if rejected:
        shown = "; ".join(rejected[:3]) + (f"; and {len(rejected) - 3} more" if len(rejected) > 3 else "")
        warn(f"{journal.path}: {len(rejected)} row(s) are not trusted and their episodes run again ({shown})")
    foreign = len(set(finished) - planned)
    if foreign:
        warn(f"{journal.path}: {foreign} row(s) belong to another sweep, package version or controller backend "
             "and are not used")  # fmt: skip
    return {k: v for k, v in finished.items() if k in planned}


def _run_locked(env_id, params, tasks, out, workers, backend, progress, retry_errors, plot,
                episode_fn) -> SweepResult:  # fmt: skip
    from tqdm.auto import tqdm

    journal = Journal(out / JOURNAL)
    finished = _resumable(journal, tasks)
    todo = [t for t in tasks if t.key not in finished or (retry_errors and finished[t.key].get("error"))]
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
                _run_ray(todo, workers, episode_fn, on_row, bar)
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
