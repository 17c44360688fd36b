"""Where episodes run: a local ``spawn`` process pool or Ray; each calls ``on_row`` for every finished row."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import threading
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from impedance_gym.evaluation.checks import warn
from impedance_gym.evaluation.episodes import InvalidConfigError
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
                                      initializer=_worker_init, initargs=(os.getpid(),))  # fmt: skip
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


# -- Ray -------------------------------------------------------------------------------------------------
RAY_PROBE_TIMEOUT_S = 5.0  # a --ray-address host:port must answer gRPC within this
RAY_CONNECT_TIMEOUT_S = 15.0  # and ray.init must have connected within this (the CLI promises < 30 s in all)
_LOOPBACK = frozenset({"127.0.0.1", "::1", "::ffff:127.0.0.1", "localhost"})
# Ray turns a node address of 127.0.0.1 into the host's network address unless this variable is "0" (read by
# ray._private.ray_constants at import, by the driver and by every Ray process it starts)
_RAY_LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


@contextlib.contextmanager
def ray_session(workers: int | None, ray_address: str | None, enabled: bool = True):
    """Ray for the length of the ``with``: connect to ``ray_address``, or start a private instance with
    ``workers`` CPUs bound to loopback; yields the episodes to keep in flight (a cluster: its CPU count when
    ``workers`` is None). Ray already initialised in this process is used as it is. Bad addresses raise
    :class:`InvalidConfigError` within ``RAY_PROBE_TIMEOUT_S + RAY_CONNECT_TIMEOUT_S``."""
    if not enabled:
        yield workers
        return
    import ray

    started = not ray.is_initialized()
    if started:
        if ray_address:
            _connect(ray, ray_address)
        else:
            _start_private(ray, int(workers or 1))
    try:
        if ray_address and workers is None:
            workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        yield workers
    finally:
        if started:
            ray.shutdown()


def _host_port(address: str) -> tuple[str, int] | None:
    """``host:port`` (or ``ray://host:port``, ``[v6]:port``) -> (host, port); None for ``auto`` and the like."""
    target = address.split("://", 1)[-1].strip()
    host, sep, port = target.rpartition(":")
    if not sep:
        return None
    if not port.isdigit() or not 0 < int(port) < 65536 or not host.strip("[]"):
        raise InvalidConfigError(f"--ray-address must be auto or HOST:PORT (e.g. 10.0.0.5:6379), got {address!r}")
    return host.strip("[]"), int(port)


def _connect(ray, address: str) -> None:
    """``ray.init(address=...)``, failing fast: a HOST:PORT must answer gRPC (Ray's protocol) within
    ``RAY_PROBE_TIMEOUT_S`` (Ray itself retries a dead address for minutes), and the whole connection must be
    made within ``RAY_CONNECT_TIMEOUT_S``."""
    import grpc  # a dependency of ray

    where = _host_port(address)
    if where is not None:
        host, port = where
        target = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        channel = grpc.insecure_channel(target)
        try:
            grpc.channel_ready_future(channel).result(timeout=RAY_PROBE_TIMEOUT_S)
        except grpc.FutureTimeoutError:
            raise InvalidConfigError(f"--ray-address {address}: no Ray cluster answers there (nothing speaking "
                                     f"gRPC within {RAY_PROBE_TIMEOUT_S:g} s); start one with 'ray start --head' "
                                     "or check the address 'ray start' printed") from None  # fmt: skip
        finally:
            channel.close()
    outcome: dict[str, BaseException | None] = {}

    def init() -> None:
        try:
            ray.init(address=address, log_to_driver=False)
            outcome["error"] = None
        except BaseException as exc:  # noqa: BLE001 -- reported below; ray raises SystemExit on some failures
            outcome["error"] = exc

    # a cluster on loopback (127.0.0.1:PORT): Ray would connect to the host's network address instead, where a
    # cluster bound to loopback does not listen
    loopback = where is not None and where[0] in _LOOPBACK
    with _loopback_only() if loopback else contextlib.nullcontext():
        thread = threading.Thread(target=init, name="impedance-gym-ray-connect", daemon=True)
        thread.start()
        thread.join(RAY_CONNECT_TIMEOUT_S)
    if thread.is_alive():  # still retrying: leave the daemon thread, it dies with the process
        raise InvalidConfigError(f"--ray-address {address}: could not connect to a Ray cluster within "
                                 f"{RAY_CONNECT_TIMEOUT_S:g} s")  # fmt: skip
    error = outcome.get("error")
    if error is not None:
        first = str(error).strip().splitlines()[0] if str(error).strip() else ""
        raise InvalidConfigError(f"--ray-address {address}: could not connect to a Ray cluster "
                                 f"({type(error).__name__}: {first})") from None  # fmt: skip


@contextlib.contextmanager
def _loopback_only():
    """For the ``with``: Ray keeps a node address of 127.0.0.1 as it is (it turns it into the host's network
    address otherwise), in this process and in the processes it starts meanwhile; restored afterwards."""
    saved_env = os.environ.get(_RAY_LOCAL_ONLY_ENV)
    os.environ[_RAY_LOCAL_ONLY_ENV] = "0"  # the processes ray.init starts resolve their address to loopback
    try:
        from ray._private import ray_constants  # private: the driver read the variable when ray was imported
    except ImportError:  # pragma: no cover - a Ray that moved it; the listener check below still reports
        ray_constants = None
    saved_flag = getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    if ray_constants is not None:
        ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        if ray_constants is not None:
            ray_constants.ENABLE_RAY_CLUSTER = saved_flag
        if saved_env is None:
            os.environ.pop(_RAY_LOCAL_ONLY_ENV, None)
        else:
            os.environ[_RAY_LOCAL_ONLY_ENV] = saved_env


def _start_private(ray, workers: int) -> None:
    """A Ray instance for this sweep only, every service bound to loopback; says which ports are not."""
    with _loopback_only():
        ray.init(num_cpus=workers, include_dashboard=False, dashboard_host="127.0.0.1",
                 _node_ip_address="127.0.0.1", log_to_driver=False)  # fmt: skip
    exposed = exposed_listeners()
    if exposed:
        warn("the private Ray instance listens beyond loopback on " + ", ".join(exposed) + "; firewall these "
             "ports (see the README, Sweeps) or run the sweep with --backend local")  # fmt: skip


def exposed_listeners() -> list[str]:
    """Listening TCP sockets of this process and its descendants (Ray's services) not bound to loopback,
    as ``"ADDRESS:PORT (process)"``; uses psutil, which Ray ships."""
    import psutil
    import ray  # noqa: F401  (puts Ray's bundled psutil on the path)

    me = psutil.Process()
    found = []
    for proc in [me, *me.children(recursive=True)]:
        try:
            conns = proc.net_connections(kind="inet") if hasattr(proc, "net_connections") else proc.connections("inet")
            name = proc.name()
        except psutil.Error:
            continue
        for conn in conns:
            if conn.status == psutil.CONN_LISTEN and conn.laddr and conn.laddr.ip not in _LOOPBACK:
                found.append(f"{conn.laddr.ip}:{conn.laddr.port} ({name})")
    return sorted(set(found))


def _run_ray(todo, workers, episode_fn, on_row, progress_bar) -> None:
    """Ray tasks (one CPU each), at most ~2 x workers in flight; Ray must be initialised (:func:`ray_session`)."""
    import ray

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
