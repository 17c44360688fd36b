"""Where episodes run: a local ``spawn`` process pool or Ray; each calls ``on_row`` for every finished row."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from impedance_gym.evaluation.sweep.episode import _call, _error_row, _worker_init
from impedance_gym.evaluation.sweep.grid import SweepTask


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
