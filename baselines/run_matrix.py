"""The PPO run matrix (tasks x action modes x seeds of ``matrix.json``) as one command, on a local process pool
or on a Ray cluster; finished runs are skipped, unfinished ones resume from their last checkpoint.

Each run is ``train_ppo.py`` in a fresh process of its own (a pool worker that serves one run, or a Ray task
with ``max_calls=1`` and ``num_cpus`` CPUs), one torch thread, the budget and hyperparameters from
``configs/<ENV>_<MODE>.json``, output in ``<runs-dir>/<ENV>_<MODE>_s<SEED>`` and its log in
``<runs-dir>/<ENV>_<MODE>_s<SEED>.log``. The same seed gives the same run on either backend.

A task with ``stages`` in ``matrix.json`` (DoorOpen-v0: issue 9's two-stage recipe) trains a chain in that one
process: stage 1 (its config file, the task's stiffness range) in ``<runs-dir>/stage1/<ENV>_<MODE>_s<SEED>``; the
stopping rule on it (``validate_checkpoints.py --select`` at the next stage's ``start_from`` values and episodes,
rows in its ``validation.csv``); its reported model exported to its ``reported/`` folder; then the next stage from
those weights and observation statistics (``init_from``), at its own stiffness range with its ``override`` merged
into the config, the last stage in ``<runs-dir>/<ENV>_<MODE>_s<SEED>`` (what ``select_all.sh``,
``summarize_runs.py`` and ``export_models.py`` read). A stopped chain resumes in the stage it stopped in; a
``--override`` applies to every stage (its keys win over a stage's).

    python baselines/run_matrix.py --backend local --jobs 2
    python baselines/run_matrix.py --envs ButtonPress-v0 --modes goal_delta --seeds 0,1,2,3,4 \\
        --backend ray --ray-address 10.0.0.5:6379

With Ray, the runs directory must be on a filesystem that every node sees (it holds the checkpoints a resumed
run starts from), and every node needs this checkout and the ``[rl]`` extra.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

BASELINES = Path(__file__).resolve().parent
MATRIX_FILE = BASELINES / "matrix.json"
STATUS_FILE = "matrix_status.json"  # in --runs-dir: the status of every run of the last matrix command
STOP_GRACE_S = 30.0  # a stopped matrix gives its runs this long to save before they are killed
REPORTED_DIR = "reported"  # in an earlier stage's run folder: its reported model, where the next stage starts


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--matrix", default=str(MATRIX_FILE), help="matrix file (default: baselines/matrix.json)")
    p.add_argument("--envs", default=None, help="comma-separated env ids (default: every task of the matrix)")
    p.add_argument("--modes", default=None, help="comma-separated action modes (default: the matrix's)")
    p.add_argument("--seeds", default=None, help="comma-separated seeds (default: the matrix's)")
    p.add_argument("--steps-scale", type=float, default=1.0,
                   help="multiply every run's total_timesteps by this (e.g. 0.1 for a trial matrix)")
    p.add_argument("--runs-dir", default="baselines/runs", help="where the run folders go (default: baselines/runs)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool (default) or Ray (pip install 'impedance-gym[ray]')")
    p.add_argument("--ray-address", default=None,
                   help="connect to this Ray cluster (HOST:PORT or auto); default: start a private one on loopback")
    p.add_argument("--jobs", type=int, default=None,
                   help="runs at a time (local default: CPU count / --cpus-per-run; Ray default: as many as the "
                        "cluster's CPUs allow)")
    p.add_argument("--cpus-per-run", type=int, default=None,
                   help="CPUs each run needs (Ray's num_cpus; default: 1 for vec_env dummy, else n_envs)")
    p.add_argument("--max-wall-time", type=float, default=None,
                   help="seconds per session of a run (default: the matrix's max_wall_time); a run stopped by it "
                        "resumes next time")
    # passed on to every train_ppo.py run (default: the config files' values)
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--eval-freq", type=int, default=None)
    p.add_argument("--n-eval-episodes", type=int, default=None)
    p.add_argument("--checkpoint-freq", type=int, default=None)
    p.add_argument("--override", default=None, help="JSON object merged into every run's config (every stage's)")
    p.add_argument("--stages", type=int, default=None,
                   help="train only the first N stages of a task with stages (default: all; 1: its first stage "
                        "alone, in <runs-dir>/<ENV>_<MODE>_s<SEED>, as for a task without stages)")
    p.add_argument("--verbose", type=int, default=1, help="train_ppo.py --verbose (its log goes to the .log file)")
    p.add_argument("--dry-run", action="store_true", help="list the runs and what would happen to each; train none")
    args = p.parse_args(argv)
    if args.ray_address and args.backend != "ray":
        p.error("--ray-address needs --backend ray")
    if args.steps_scale <= 0 or (args.jobs is not None and args.jobs < 1) or (args.stages is not None
                                                                            and args.stages < 1):
        p.error("--steps-scale must be > 0, --jobs and --stages >= 1")
    return args


def _split(text: str | None, default: list, cast=str) -> list:
    return default if text is None else [cast(v.strip()) for v in text.split(",") if v.strip()]


def load_matrix(path: str | os.PathLike = MATRIX_FILE) -> dict[str, Any]:
    matrix = json.loads(Path(path).read_text())
    matrix.pop("_comment", None)
    for key in ("tasks", "modes", "seeds"):
        if key not in matrix:
            raise SystemExit(f"{path}: no {key!r}")
    return matrix


def plan(args: argparse.Namespace, matrix: dict[str, Any]) -> list[dict[str, Any]]:
    """The runs of the matrix the arguments select, each with its ``train_ppo.py`` argument list."""
    sys.path.insert(0, str(BASELINES))
    import train_ppo

    envs = _split(args.envs, list(matrix["tasks"]))
    unknown = [e for e in envs if e not in matrix["tasks"]]
    if unknown:
        raise SystemExit(f"not in the matrix: {unknown} (tasks: {list(matrix['tasks'])}; add one to {args.matrix})")
    modes = _split(args.modes, list(matrix["modes"]))
    bad = [m for m in modes if m not in train_ppo.ACTION_MODES]
    if bad:
        raise SystemExit(f"unknown action modes {bad}; choose from {train_ppo.ACTION_MODES}")
    seeds = _split(args.seeds, list(matrix["seeds"]), int)
    wall = args.max_wall_time if args.max_wall_time is not None else matrix.get("max_wall_time")
    runs_dir = Path(args.runs_dir)
    cli_override = json.loads(args.override) if args.override else {}
    runs = []
    for env in envs:
        task = matrix["tasks"][env]
        stages = [{"stiffness": task["stiffness"]}, *check_stages(env, task.get("stages", []))][:args.stages]
        for mode in modes:
            config = train_ppo.load_config(env, mode)
            # a task may list more seeds for one mode (the headline goal_delta rows): "seeds": {"goal_delta": [...]}
            mode_seeds = seeds if args.seeds else list(task.get("seeds", {}).get(mode, seeds))
            for seed in mode_seeds:
                name = f"{env}_{mode}_s{seed}"
                chain = []
                for k, stage in enumerate(stages, start=1):
                    # the last stage is the run (<runs-dir>/<name>); stage k before it in <runs-dir>/stage<k>/<name>,
                    # its reported model exported to <that folder>/reported, where the next stage starts from
                    out = runs_dir / name if k == len(stages) else runs_dir / f"stage{k}" / name
                    override = {**stage.get("override", {}), **cli_override}
                    if k > 1:
                        override["init_from"] = str(Path(chain[-1]["out"]) / REPORTED_DIR)
                    merged = {**config, **override}
                    total = max(1, round(int(merged.get("total_timesteps", 100_000)) * args.steps_scale))
                    low, high = stage["stiffness"]
                    argv = ["--env", env, "--action-mode", mode, "--stiffness", f"{low:g}", f"{high:g}",
                            "--total-timesteps", str(total), "--seed", str(seed), "--out", str(out),
                            "--verbose", str(args.verbose)]
                    for flag, value in (("--max-wall-time", wall), ("--n-envs", args.n_envs),
                                        ("--eval-freq", args.eval_freq), ("--n-eval-episodes", args.n_eval_episodes),
                                        ("--checkpoint-freq", args.checkpoint_freq),
                                        ("--override", json.dumps(override) if override else None)):
                        if value is not None:
                            argv += [flag, str(value)]
                    if k > 1:  # the stopping rule on the previous stage: which of its models this one starts from
                        rule = stage["start_from"]
                        previous = Path(chain[-1]["out"])
                        chain[-1]["select"] = [
                            "--runs", str(previous.parent), "--glob", previous.name,
                            "--values", ",".join(f"{v:g}" for v in rule["values"]),
                            "--episodes", str(rule["episodes"]), "--select",
                            *(["--env-kwargs", json.dumps(rule["env_kwargs"])] if "env_kwargs" in rule else []),
                            "--out", str(previous / "validation.csv")]
                    chain.append({"stage": k, "out": str(out), "total": total, "argv": argv})
                n_envs = int(args.n_envs or config.get("n_envs", 1))
                cpus = args.cpus_per_run or (1 if config.get("vec_env", "subproc") == "dummy" or n_envs == 1
                                             else n_envs)
                runs.append({"name": name, "env": env, "mode": mode, "seed": seed, "total": chain[-1]["total"],
                             "cpus": cpus, "out": chain[-1]["out"], "log": str(runs_dir / f"{name}.log"),
                             "argv": chain[-1]["argv"], "chain": chain,
                             "baselines": str(BASELINES), "cwd": os.getcwd()})
    return runs


def check_stages(env: str, stages: Any) -> list[dict[str, Any]]:
    """A task's ``stages`` of ``matrix.json`` (what follows its first run, in order), checked: each an object with
    ``stiffness`` [low, high], ``start_from`` (the stopping rule on the previous stage: ``values``, ``episodes``,
    optional ``env_kwargs``) and an optional ``override`` (config keys merged into the task's config file)."""
    if not isinstance(stages, list):
        raise SystemExit(f"{env}: stages must be a list, got {stages!r}")
    for i, stage in enumerate(stages, start=2):
        where = f"{env}: stage {i}"
        if not isinstance(stage, dict) or not {"stiffness", "start_from"} <= set(stage) \
                or set(stage) - {"stiffness", "start_from", "override", "_comment"}:
            raise SystemExit(f"{where} must have the keys stiffness, start_from (and optionally override), got "
                             f"{stage!r}")
        low_high = stage["stiffness"]
        if not (isinstance(low_high, list) and len(low_high) == 2 and all(isinstance(v, (int, float)) and v > 0
                                                                           for v in low_high)
                and low_high[0] <= low_high[1]):
            raise SystemExit(f"{where}: stiffness must be [low, high] with 0 < low <= high, got {low_high!r}")
        rule = stage["start_from"]
        if not isinstance(rule, dict) or not {"values", "episodes"} <= set(rule) or not rule["values"] \
                or not isinstance(rule["episodes"], int) or rule["episodes"] < 1:
            raise SystemExit(f"{where}: start_from must have values (a list) and episodes (>= 1), got {rule!r}")
        if not isinstance(stage.get("override", {}), dict) or "init_from" in stage.get("override", {}):
            raise SystemExit(f"{where}: override must be an object without init_from (the previous stage is)")
    return stages


def current_stage(spec: dict[str, Any]) -> dict[str, Any]:
    """The first stage of a run that is not finished (the last one when all are)."""
    import train_ppo

    return next((s for s in spec["chain"] if not train_ppo.is_finished(s["out"], s["total"])), spec["chain"][-1])


def run_chain(chain: list[dict[str, Any]]) -> None:
    """Train (or resume) each stage of a run that is not finished; between stages, apply the stopping rule to the
    stage just trained (``validate_checkpoints.py --select``, unless its ``selected.json`` exists) and export
    its reported model to ``<stage>/reported``. Stops after a stage that its wall-time limit stopped."""
    import export_models
    import train_ppo
    import validate_checkpoints

    for stage in chain:
        out = Path(stage["out"])
        if not train_ppo.is_finished(out, stage["total"]):
            if len(chain) > 1:
                print(f"== stage {stage['stage']} of {len(chain)}: {out}", flush=True)
            train_ppo.main(stage["argv"])
            if not train_ppo.is_finished(out, stage["total"]):  # stopped by --max-wall-time: resume next time
                return
        if stage.get("select"):
            if not (out / validate_checkpoints.SELECTED_FILE).is_file():
                validate_checkpoints.main(stage["select"])
            reported = out / REPORTED_DIR
            chosen = json.loads((out / validate_checkpoints.SELECTED_FILE).read_text())["step"]
            if not (reported / validate_checkpoints.SELECTED_FILE).is_file() or json.loads(
                    (reported / validate_checkpoints.SELECTED_FILE).read_text())["step"] != chosen:
                export_models.export_run(out, reported)


_STOP = None  # in a local pool worker: the matrix's stop event (set once the matrix is stopping)


def _worker_init(stop) -> None:
    global _STOP
    _STOP = stop


def train_run(spec: dict[str, Any]) -> dict[str, Any]:
    """One run in this (fresh) process: ``train_ppo.main(spec['argv'])`` with its output in the run's log file;
    returns the run's status. Runs in a local pool worker and in a Ray task alike."""
    import traceback

    if _STOP is not None and _STOP.is_set():  # a run the pool had queued before the matrix was stopped
        return {"name": spec["name"], "status": "not started", "num_timesteps": 0, "total_timesteps": spec["total"],
                "resumed": False, "wall_s": 0.0, "error": "stopped before it started", "pid": os.getpid(),
                "node": None}

    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    os.chdir(spec["cwd"])  # the run's relative paths mean what they meant to the matrix command
    Path(spec["log"]).parent.mkdir(parents=True, exist_ok=True)
    log = open(spec["log"], "a", buffering=1)
    os.dup2(log.fileno(), 1)
    os.dup2(log.fileno(), 2)
    sys.stdout = sys.stderr = log
    print(f"== {spec['name']}: start {time.strftime('%Y-%m-%d %H:%M:%S', time.gmtime())} UTC, pid {os.getpid()}")
    if spec["baselines"] not in sys.path:
        sys.path.insert(0, spec["baselines"])
    import torch

    torch.set_num_threads(1)
    import train_ppo

    error = None
    start = time.perf_counter()
    try:
        run_chain(spec["chain"])
    except KeyboardInterrupt as exc:  # SIGTERM / SIGINT / ray.cancel: train_ppo saved what it had
        error = f"stopped ({exc or 'interrupted'})"
    except SystemExit as exc:
        error = f"SystemExit: {exc}"
    except Exception as exc:  # noqa: BLE001 -- reported in the matrix's table, the traceback in the log
        traceback.print_exc()
        error = f"{type(exc).__name__}: {exc}"
    last = current_stage(spec)
    run = train_ppo.read_run(last["out"]) or {}
    node = None
    if "ray" in sys.modules:
        import ray

        if ray.is_initialized():
            node = ray.get_runtime_context().get_node_id()
    print(f"== {spec['name']}: end, {run.get('status')}, {run.get('num_timesteps')} env steps"
          + (f", {error}" if error else ""))
    status = run.get("status") or "failed"
    if error and not error.startswith("stopped"):
        status = "failed"
    return {"name": spec["name"], "status": status, "num_timesteps": run.get("num_timesteps", 0),
            "total_timesteps": spec["total"],
            "resumed": bool(run.get("resumed")), "wall_s": time.perf_counter() - start, "error": error,
            "pid": os.getpid(), "node": node}


def _stop_signal(signum, frame):  # SIGTERM to the matrix: stop like Ctrl-C (the runs save their state)
    raise KeyboardInterrupt(f"signal {signum}")


def run_local(todo: list[dict], jobs: int, report) -> None:
    """A spawn process pool; each worker process serves one run (``max_tasks_per_child=1``)."""
    import concurrent.futures as cf
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=context, max_tasks_per_child=1,
                                  initializer=_worker_init, initargs=(stop,))
    # at most `jobs` runs submitted at a time: the pool never holds a queued run, so a stopped matrix has only
    # running runs to wait for (a queued one would keep the pool's manager thread, and the exit, waiting)
    pending = list(todo)
    inflight: dict[Any, dict] = {}
    try:
        while pending or inflight:
            while pending and len(inflight) < jobs:
                spec = pending.pop(0)
                inflight[pool.submit(train_run, spec)] = spec
            done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                spec = inflight.pop(fut)
                try:
                    report(fut.result())
                except Exception as exc:  # noqa: BLE001 -- a worker that died (OOM kill, segfault)
                    report({"name": spec["name"], "status": "failed", "error": f"{type(exc).__name__}: {exc}"})
    except BaseException:
        # the pool's own dict of worker processes: shutdown() drops the pool's reference to it, and its manager
        # thread adds to it the replacement workers that max_tasks_per_child starts when a worker exits; a run
        # submitted as the stop came sees the stop event and returns at once
        stop.set()
        workers = getattr(pool, "_processes", None) or {}
        pool.shutdown(wait=False, cancel_futures=True)
        signalled: set[int] = set()
        deadline = time.monotonic() + STOP_GRACE_S
        quiet_since = None
        while time.monotonic() < deadline:  # SIGTERM: train_ppo saves the model and run.json, then exits
            alive = [p for p in list(workers.values()) if p.is_alive()]
            for process in alive:
                if process.pid not in signalled:
                    os.kill(process.pid, signal.SIGTERM)
                    signalled.add(process.pid)
            if alive:
                quiet_since = None
            elif quiet_since is None:
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since > 0.5:  # no worker, and no replacement starting
                break
            time.sleep(0.05)
        for process in list(workers.values()):
            if process.is_alive():
                process.kill()
        raise
    pool.shutdown(wait=True)


def run_ray(todo: list[dict], jobs: int | None, address: str | None, report) -> None:
    """One Ray task per run (``num_cpus`` = the run's CPUs, ``max_calls=1``: a fresh worker process each), on the
    cluster at ``address`` or on a private Ray instance bound to loopback (the sweep's ``ray_session``)."""
    import ray

    from impedance_gym.evaluation.episodes import InvalidConfigError
    from impedance_gym.evaluation.sweep.executors import ray_session

    private_cpus = None if address else (jobs or max(1, (os.cpu_count() or 1))) * max(s["cpus"] for s in todo)
    try:
        with ray_session(private_cpus, address):
            _submit_ray(ray, todo, jobs, report)
    except InvalidConfigError as exc:  # a --ray-address where no cluster answers: exit 2 within ~20 s
        print(f"run_matrix.py: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def _submit_ray(ray, todo: list[dict], jobs: int | None, report) -> None:
    if __name__ != "__main__":  # imported (tests): the workers cannot import this file, ship it by value
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    remote = ray.remote(max_calls=1, max_retries=1)(train_run)  # a lost node: run again, resuming
    queue = list(reversed(todo))
    inflight: dict[Any, dict] = {}
    limit = jobs or len(todo)
    try:
        while queue or inflight:
            while queue and len(inflight) < limit:
                spec = queue.pop()
                inflight[remote.options(num_cpus=spec["cpus"], name=spec["name"]).remote(spec)] = spec
            done, _ = ray.wait(list(inflight), num_returns=1)
            for ref in done:
                spec = inflight.pop(ref)
                try:
                    report(ray.get(ref))
                except Exception as exc:  # noqa: BLE001 -- a worker crash, an OOM kill
                    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                    report({"name": spec["name"], "status": "failed", "error": f"{type(exc).__name__}: {first}"})
    except BaseException:
        for ref in inflight:  # KeyboardInterrupt in each task: train_ppo saves, then the worker exits
            ray.cancel(ref)
        ray.wait(list(inflight), num_returns=len(inflight), timeout=STOP_GRACE_S)
        for ref in inflight:
            ray.cancel(ref, force=True)
        raise


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) every selected run that is not finished; returns 0 when all are finished."""
    args = parse_args(argv)
    sys.path.insert(0, str(BASELINES))
    import train_ppo

    runs = plan(args, load_matrix(args.matrix))
    todo, results = [], {}
    for spec in runs:
        if train_ppo.is_finished(spec["out"], spec["total"]):
            print(f"skip {spec['name']} (finished)", flush=True)
            results[spec["name"]] = {"name": spec["name"], "status": "skipped (finished)",
                                     "num_timesteps": train_ppo.read_run(spec["out"])["num_timesteps"]}
            continue
        stage = current_stage(spec)
        latest = train_ppo.latest_checkpoint(stage["out"])
        what = f"resume from {latest['step']} env steps" if latest else "start"
        if len(spec["chain"]) > 1:
            what += f" stage {stage['stage']} of {len(spec['chain'])}"
        print(f"{'would ' if args.dry_run else ''}{what}: {spec['name']} ({stage['total']} env steps, "
              f"{spec['cpus']} CPU)", flush=True)
        todo.append(spec)
    if args.dry_run or not todo:
        return 0

    def report(result: dict) -> None:
        results[result["name"]] = result
        extra = f" ({result['error']})" if result.get("error") else ""
        print(f"{result['status']} {result['name']}: {result.get('num_timesteps', 0)} env steps"
              f"{', resumed' if result.get('resumed') else ''}{extra}", flush=True)

    previous = signal.signal(signal.SIGTERM, _stop_signal)
    start = time.perf_counter()
    try:
        if args.backend == "local":
            jobs = args.jobs or max(1, (os.cpu_count() or 1) // max(s["cpus"] for s in todo))
            run_local(todo, min(jobs, len(todo)), report)
        else:
            run_ray(todo, args.jobs, args.ray_address, report)
    finally:
        signal.signal(signal.SIGTERM, previous)
        Path(args.runs_dir).mkdir(parents=True, exist_ok=True)
        status = {"backend": args.backend, "wall_s": time.perf_counter() - start,
                  "runs": [results.get(s["name"], {"name": s["name"], "status": "not run"}) for s in runs]}
        train_ppo._write_json(Path(args.runs_dir) / STATUS_FILE, status)
    unfinished = [s["name"] for s in runs if not train_ppo.is_finished(s["out"], s["total"])]
    if unfinished:
        print(f"{len(unfinished)} of {len(runs)} runs not finished: {unfinished}; run the same command again to "
              "resume them", flush=True)
        return 1
    print(f"all {len(runs)} runs finished ({time.perf_counter() - start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt as exc:
        print(f"stopped ({exc or 'interrupted'}); the runs saved their state: run the same command again to resume",
              file=sys.stderr)
        sys.exit(130)
