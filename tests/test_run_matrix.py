"""baselines/run_matrix.py and resumable train_ppo.py runs: the plan read from matrix.json and the configs, resume
from the last checkpoint, skipping finished runs, the same result on the local and the Ray backend, a two-node
Ray cluster on loopback (the matrix and ``impedance-gym sweep`` on it), and loading a saved model.

Needs the ``[rl]`` extra (torch, stable-baselines3); the whole file is skipped without it. The Ray tests are
skipped when ``ray`` is not importable.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

_NEEDS = "the PPO baselines need the [rl] extra (torch, stable-baselines3): pip install '.[rl]'"
pytest.importorskip("torch", reason=_NEEDS)
pytest.importorskip("stable_baselines3", reason=_NEEDS)

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

import impedance_gym  # noqa: E402, F401

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
sys.path.insert(0, str(BASELINES))

import run_matrix  # noqa: E402
import train_ppo  # noqa: E402

# a tiny PPO: 2 envs x 64 steps per rollout, one epoch
TINY = json.dumps({"n_steps": 64, "batch_size": 64, "n_epochs": 1, "vec_env": "dummy", "warm_start": None})  # no BC
TINY_MATRIX = ["--envs", "ButtonPress-v0", "--modes", "goal_delta", "--n-envs", "2", "--eval-freq", "256",
               "--n-eval-episodes", "1", "--checkpoint-freq", "256", "--override", TINY, "--verbose", "0"]
SCALE_512 = str(512 / 400_000)  # ButtonPress-v0's budget is 0.4 M env steps
SCALE_1024 = str(1024 / 400_000)


def _env() -> dict[str, str]:
    """The environment for subprocesses: this checkout first on PYTHONPATH."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}


def _matrix_cli(*argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BASELINES / "run_matrix.py"), *argv], capture_output=True,
                          text=True, timeout=timeout, env=_env(), cwd=ROOT)


def _params(model_zip: Path) -> dict:
    from stable_baselines3 import PPO

    return PPO.load(model_zip, device="cpu").policy.state_dict()


def _same_params(a: Path, b: Path) -> bool:
    import torch

    pa, pb = _params(a), _params(b)
    return pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)


class StopAfterFirstCheckpoint(BaseCallback):
    """Sends this process SIGTERM (train_ppo's own stop path) once the first checkpoint is complete and training
    has gone on past it, i.e. what a ``kill`` in the middle of a run does."""

    def __init__(self, out: Path):
        super().__init__()
        self.latest = out / "checkpoints" / train_ppo.LATEST_FILE
        self.sent = False

    def _on_step(self) -> bool:
        if not self.sent and self.latest.is_file() and self.num_timesteps > json.loads(self.latest.read_text())["step"]:
            self.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
        return True


# -- the plan ----------------------------------------------------------------------------------------------------
def test_plan_reads_the_matrix_and_the_budgets_of_the_config_files(tmp_path):
    matrix = run_matrix.load_matrix()
    runs = run_matrix.plan(run_matrix.parse_args(["--runs-dir", str(tmp_path)]), matrix)
    extra = sum(len(s) - len(matrix["seeds"]) for t in matrix["tasks"].values() for s in t.get("seeds", {}).values())
    assert len(runs) == len(matrix["tasks"]) * len(matrix["modes"]) * len(matrix["seeds"]) + extra == 34
    assert [s["seed"] for s in runs if (s["env"], s["mode"]) == ("ButtonPress-v0", "goal_delta")] == list(range(10))
    for spec in runs:
        config = train_ppo.load_config(spec["env"], spec["mode"])
        assert spec["total"] == config["total_timesteps"]  # 0.4 M, demonstrations included
        task = matrix["tasks"][spec["env"]]
        stages = [task, *task.get("stages", [])]  # the door: a second stage on stiffer doors
        assert len(spec["chain"]) == len(stages) and spec["chain"][-1]["argv"] == spec["argv"]
        for k, (stage, step) in enumerate(zip(stages, spec["chain"], strict=True), start=1):
            low, high = stage["stiffness"]
            args = train_ppo.parse_args(step["argv"])  # what the stage will be called with
            assert (args.env, args.action_mode, args.seed) == (spec["env"], spec["mode"], spec["seed"])
            assert args.stiffness == [low, high] and args.total_timesteps == step["total"]
            assert args.max_wall_time == matrix["max_wall_time"]
            assert Path(args.out) == (tmp_path / spec["name"] if k == len(stages) else tmp_path / f"stage{k}" /
                                      spec["name"])
            if k > 1:
                assert json.loads(args.override)["init_from"] == str(Path(spec["chain"][k - 2]["out"]) / "reported")
        assert spec["cpus"] == 1  # vec_env "dummy": the 8 envs step in the run's own process
    assert {s["total"] for s in runs} == {400_000}
    small = run_matrix.plan(run_matrix.parse_args(["--envs", "KnobTurn-v0", "--modes", "goal_delta", "--seeds", "4,5",
                                                   "--steps-scale", "0.01", "--cpus-per-run", "3"]), matrix)
    assert [(s["name"], s["total"], s["cpus"]) for s in small] == [
        ("KnobTurn-v0_goal_delta_s4", 4000, 3), ("KnobTurn-v0_goal_delta_s5", 4000, 3)]
    with pytest.raises(SystemExit, match="not in the matrix"):
        run_matrix.plan(run_matrix.parse_args(["--envs", "NoSuchTask-v0"]), matrix)
    with pytest.raises(SystemExit, match="unknown action modes"):
        run_matrix.plan(run_matrix.parse_args(["--modes", "teleport"]), matrix)
    with pytest.raises(SystemExit):
        run_matrix.parse_args(["--ray-address", "127.0.0.1:1"])  # needs --backend ray


def test_run_all_sh_is_the_matrix_command(tmp_path):
    proc = subprocess.run(["bash", str(BASELINES / "run_all.sh"), "--dry-run", "--runs-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=120, env={**_env(), "PYTHON": sys.executable})
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [line for line in proc.stdout.splitlines() if line.startswith("would start")]
    assert len(lines) == 34 and "would start: ButtonPress-v0_goal_delta_s0 (400000 env steps, 1 CPU)" == lines[0]
    door = [line for line in lines if "DoorOpen-v0" in line]  # two stages: the first comes first
    assert len(door) == 9 and all(line.startswith("would start stage 1 of 2: ") for line in door)
    assert not list(tmp_path.iterdir())  # a dry run trains nothing


# -- resume ------------------------------------------------------------------------------------------------------
def test_rng_states_round_trip_through_json():
    import random

    import torch
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env("ButtonPress-v0", n_envs=2, seed=7)
    try:
        env.reset()
        state = json.loads(json.dumps(train_ppo.rng_state(env)))  # as a checkpoint stores it
        draws = (random.random(), np.random.rand(), torch.rand(1).item())  # noqa: NPY002
        first = env.reset()
        train_ppo.restore_rng_state(state, env)
        assert (random.random(), np.random.rand(), torch.rand(1).item()) == draws  # noqa: NPY002
        np.testing.assert_array_equal(env.reset(), first)  # the envs continue the saved stream
        env.seed(7)  # (and that stream is not the one a fresh seed gives: the check above can fail)
        assert not np.array_equal(env.reset(), first)
    finally:
        env.close()


def test_a_stopped_run_resumes_from_its_last_checkpoint_and_a_finished_one_is_left_alone(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["--env", "ButtonPress-v0", "--total-timesteps", "1024", "--seed", "3", "--n-envs", "2", "--out", str(out),
            "--eval-freq", "256", "--n-eval-episodes", "1", "--checkpoint-freq", "256", "--verbose", "0",
            "--override", TINY]
    with pytest.raises(KeyboardInterrupt):  # SIGTERM after the first checkpoint, as `kill` would
        train_ppo.main(argv, callbacks=[StopAfterFirstCheckpoint(out)])
    stopped = json.loads((out / train_ppo.RUN_FILE).read_text())
    assert stopped["status"] == "stopped" and stopped["num_timesteps"] == 256  # resumes from the checkpoint
    assert stopped["steps_reached"] > 256 and not stopped["resumed"]
    latest = train_ppo.latest_checkpoint(out)
    assert latest["step"] == 256
    saved = json.loads((out / "checkpoints" / latest["state"]).read_text())
    assert {"python", "numpy", "torch", "envs"} <= set(saved["rng"]) and len(saved["rng"]["envs"]) == 2
    assert len(saved["eval_rng"]) == 1  # the evaluation env's stream too
    from stable_baselines3 import PPO

    ckpt = PPO.load(out / "checkpoints" / latest["model"], device="cpu")
    assert ckpt.num_timesteps == 256 and ckpt.policy.optimizer.state_dict()["state"]  # Adam moments are saved
    assert (out / "checkpoints" / latest["vecnormalize"]).is_file()

    final = train_ppo.main(argv)  # the same command again
    assert "resuming" in capsys.readouterr().out
    run = json.loads((out / train_ppo.RUN_FILE).read_text())
    assert run["status"] == "finished" and run["num_timesteps"] == 1024 and run["resumed"] is True
    assert [s["start_step"] for s in run["sessions"]] == [0, 256]
    assert run["sessions"][1]["resumed_from"] == "checkpoints/ppo_256_steps.zip"
    assert PPO.load(final, device="cpu").num_timesteps == 1024
    evals = np.load(out / "eval" / "evaluations.npz")  # the curve before the stop is kept, none is repeated
    assert evals["timesteps"].tolist() == [256, 512, 768, 1024]
    steps = [int(float(v)) for v in _csv_column(out / "progress.csv", "time/total_timesteps")]
    assert steps == sorted(steps) and max(steps) == 1024  # rows after the checkpoint were rolled back

    mtime = final.stat().st_mtime_ns
    train_ppo.main(argv)  # finished: nothing happens
    assert "already finished" in capsys.readouterr().out and final.stat().st_mtime_ns == mtime
    # a changed configuration is refused instead of resuming someone else's run
    (out / train_ppo.RUN_FILE).write_text(json.dumps({**run, "status": "stopped"}))
    with pytest.raises(SystemExit, match="another configuration.*seed"):
        train_ppo.main([*argv[:5], "4", *argv[6:]])


def _csv_column(path: Path, name: str) -> list[str]:
    import csv

    with open(path) as fh:
        return [row[name] for row in csv.DictReader(fh) if row.get(name)]


def test_the_matrix_resumes_unfinished_runs_and_skips_finished_ones(tmp_path):
    runs = tmp_path / "runs"
    argv = [*TINY_MATRIX, "--seeds", "0", "--steps-scale", SCALE_1024, "--runs-dir", str(runs)]
    spec = run_matrix.plan(run_matrix.parse_args(argv), run_matrix.load_matrix())[0]
    with pytest.raises(KeyboardInterrupt):  # the run as the matrix would start it, stopped after its checkpoint
        train_ppo.main(spec["argv"], callbacks=[StopAfterFirstCheckpoint(Path(spec["out"]))])
    proc = _matrix_cli(*argv, "--backend", "local")
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
    assert "resume from 256 env steps: ButtonPress-v0_goal_delta_s0" in proc.stdout
    assert "finished ButtonPress-v0_goal_delta_s0: 1024 env steps, resumed" in proc.stdout
    run = json.loads((Path(spec["out"]) / train_ppo.RUN_FILE).read_text())
    assert run["status"] == "finished" and run["num_timesteps"] == 1024 and run["resumed"]
    status = json.loads((runs / run_matrix.STATUS_FILE).read_text())
    assert [r["status"] for r in status["runs"]] == ["finished"]
    assert "resuming" in (runs / f"{spec['name']}.log").read_text()  # the run's output went to its log
    mtime = (Path(spec["out"]) / "final_model.zip").stat().st_mtime_ns
    proc = _matrix_cli(*argv, "--backend", "local")
    assert proc.returncode == 0 and "skip ButtonPress-v0_goal_delta_s0 (finished)" in proc.stdout, proc.stdout
    assert (Path(spec["out"]) / "final_model.zip").stat().st_mtime_ns == mtime


def test_a_staged_task_trains_its_second_stage_from_the_model_the_stopping_rule_chose(tmp_path):
    """A task with ``stages`` (matrix.json: the door's second stage): stage 1 in <runs>/stage1/<name>, the
    stopping rule on it (validate_checkpoints --select), its reported model exported to stage1/<name>/reported,
    and stage 2 as the run itself, from those weights and statistics, at its own stiffness range and override; a
    second command skips the finished chain, a bad stage is refused before anything trains."""
    matrix = {"tasks": {"ButtonPress-v0": {"stiffness": [100, 800], "stages": [
        {"stiffness": [200, 1600], "start_from": {"values": [400], "episodes": 1},
         "override": {"env_kwargs": {"torque_penalty": 7.0}}}]}},
        "modes": ["goal_delta"], "seeds": [0]}
    path = tmp_path / "matrix.json"
    path.write_text(json.dumps(matrix))
    runs = tmp_path / "runs"
    argv = [*TINY_MATRIX, "--matrix", str(path), "--steps-scale", SCALE_512, "--runs-dir", str(runs)]
    spec = run_matrix.plan(run_matrix.parse_args(argv), run_matrix.load_matrix(path))[0]
    assert [Path(s["out"]) for s in spec["chain"]] == [runs / "stage1" / spec["name"], runs / spec["name"]]
    assert Path(spec["out"]) == runs / spec["name"] and spec["total"] == 512
    alone = run_matrix.plan(run_matrix.parse_args([*argv, "--stages", "1"]), run_matrix.load_matrix(path))[0]
    assert [Path(s["out"]) for s in alone["chain"]] == [runs / spec["name"]]  # the first stage alone, as before
    assert train_ppo.parse_args(alone["argv"]).stiffness == [100, 800]
    proc = _matrix_cli(*argv, "--backend", "local")
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
    stage1, stage2 = runs / "stage1" / spec["name"], runs / spec["name"]
    chosen = json.loads((stage1 / "selected.json").read_text())
    assert chosen["validation"]["values"] == "400" and chosen["validation"]["episodes"] == 1
    assert (stage1 / "validation.csv").is_file()
    reported = stage1 / run_matrix.REPORTED_DIR
    assert json.loads((reported / "selected.json").read_text())["step"] == chosen["step"]
    assert _same_params(reported / "final_model.zip", stage1 / chosen["model"])  # the chosen checkpoint's weights
    cfg = json.loads((stage2 / "run_config.json").read_text())
    assert cfg["env_kwargs"]["stiffness"] == [200.0, 1600.0] and cfg["env_kwargs"]["torque_penalty"] == 7.0
    assert cfg["init_from"]["steps"] == chosen["step"] and Path(cfg["init_from"]["folder"]).name == "reported"
    first = json.loads((stage1 / "run_config.json").read_text())
    assert first["env_kwargs"]["stiffness"] == [100.0, 800.0] and first["env_kwargs"].get("torque_penalty") != 7.0
    assert json.loads((stage2 / train_ppo.RUN_FILE).read_text())["num_timesteps"] == 512
    assert "stage 2 of 2" in (runs / f"{spec['name']}.log").read_text()
    proc = _matrix_cli(*argv, "--backend", "local")
    assert proc.returncode == 0 and f"skip {spec['name']} (finished)" in proc.stdout, proc.stdout
    for bad, match in (({"stiffness": [5]}, "keys stiffness, start_from"),
                       ({"stiffness": [40, 5], "start_from": {"values": [5], "episodes": 1}}, "0 < low <= high"),
                       ({"stiffness": [5, 40], "start_from": {"values": [5]}}, "start_from must have"),
                       ({"stiffness": [5, 40], "start_from": {"values": [5], "episodes": 1},
                         "override": {"init_from": "x"}}, "without init_from")):
        with pytest.raises(SystemExit, match=match):
            run_matrix.check_stages("DoorOpen-v0", [bad])


# -- loading a model ---------------------------------------------------------------------------------------------
def _models(tmp_path: Path) -> list[Path]:
    """The committed models (baselines/models/<RUN>/final_model.zip), or, while there are none, a tiny one."""
    committed = sorted((BASELINES / "models").glob("*/final_model.zip"))
    if committed:
        return committed
    out = tmp_path / "ButtonPress-v0_goal_delta_s0"
    return [train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "256", "--n-envs", "2", "--out", str(out),
                            "--eval-freq", "100000", "--checkpoint-freq", "100000", "--verbose", "0",
                            "--override", TINY])]


def test_a_saved_model_loads_and_evaluates_with_evaluate_policy(tmp_path):
    for model in _models(tmp_path):
        cfg = json.loads((model.parent / "run_config.json").read_text())
        csv_path = tmp_path / f"{model.parent.name}.csv"
        proc = subprocess.run([sys.executable, str(BASELINES / "evaluate_policy.py"), "--model", str(model),
                               "--stiffness-values", "200", "--episodes", "1", "--policies", "", "--out",
                               str(csv_path)], capture_output=True, text=True, timeout=300, env=_env())
        assert proc.returncode == 0, proc.stderr[-3000:]
        # the risk is named where the file is loaded, and the statistics beside the model are the ones applied
        err = " ".join(proc.stderr.split())
        assert "executes code" in err and "trusted source" in err, proc.stderr
        if cfg.get("normalize"):
            assert f"observation statistics: {model.parent / 'vecnormalize.pkl'}" in proc.stderr
        rows = csv_path.read_text().splitlines()
        assert len(rows) == 2 and rows[1].startswith("ppo,200.0,1,")
        assert cfg["env"] in proc.stdout


# -- Ray: the same run on both backends, a two-node cluster on loopback ---------------------------------------------
_RAY_CLI = """
import os, sys
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # every process this node starts resolves to loopback
from ray._private import ray_constants, services
ray_constants.ENABLE_RAY_CLUSTER = True  # this CLI process only: allow 'ray start --address' (a second node) ...
services.resolve_ip_for_localhost = lambda host: host  # ... without turning 127.0.0.1 into the host's address
from ray.scripts.scripts import main
sys.argv = ["ray", *sys.argv[1:]]
main()
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tree(pids: list[int]) -> list:
    import psutil
    import ray  # noqa: F401  (puts Ray's bundled psutil on the path)

    procs = []
    for pid in pids:
        try:
            root = psutil.Process(pid)
            procs += [root, *root.children(recursive=True)]
        except psutil.Error:
            pass
    return procs


class LoopbackCluster:
    """A head and a second node (``ray start --block``, one CPU each), every service on 127.0.0.1, in a short
    temp dir of their own. Stopped by process id: ``ray stop`` would stop every Ray on the machine."""

    def __init__(self):
        # Ray's socket paths must stay short (a pytest tmp_path can be too long)
        self.temp = tempfile.mkdtemp(prefix="igray-", dir="/tmp" if os.path.isdir("/tmp") else None)
        self.port = _free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.nodes: list[subprocess.Popen] = []

    def _start(self, name: str, *argv: str) -> None:
        ports = ["--node-manager-port", "--object-manager-port", "--dashboard-agent-listen-port",
                 "--dashboard-agent-grpc-port", "--runtime-env-agent-port", "--metrics-export-port"]
        args = [a for flag in ports for a in (flag, str(_free_port()))]
        log = open(Path(self.temp) / f"{name}.log", "w")
        self.nodes.append(subprocess.Popen(
            [sys.executable, "-c", _RAY_CLI, "start", "--block", "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
             "--temp-dir", str(Path(self.temp) / name), "--disable-usage-stats", *args, *argv],
            stdout=log, stderr=subprocess.STDOUT, env={**_env(), "RAY_USAGE_STATS_ENABLED": "0",
                                                       # fixed by default (44217, 44227): another Ray would clash
                                                       "AUTOSCALER_METRIC_PORT": str(_free_port()),
                                                       "DASHBOARD_METRIC_PORT": str(_free_port())},
            start_new_session=True))

    def start(self) -> None:
        self._start("head", "--head", "--port", str(self.port), "--include-dashboard", "false",
                    "--dashboard-host", "127.0.0.1", "--ray-client-server-port", str(_free_port()))
        self._wait_for_gcs()
        self._start("node2", "--address", self.address)
        self._wait_for_nodes(2)

    def _wait_for_gcs(self, timeout: float = 60) -> None:
        import grpc

        channel = grpc.insecure_channel(self.address)
        try:
            grpc.channel_ready_future(channel).result(timeout=timeout)
        finally:
            channel.close()

    def _wait_for_nodes(self, n: int, timeout: float = 60) -> None:
        """Until ``n`` nodes are alive (a driver in a subprocess: this process's Ray may be set up otherwise)."""
        probe = (f"import time, ray; ray.init(address={self.address!r}, log_to_driver=False)\n"
                 f"deadline = time.monotonic() + {timeout}\n"
                 f"while len([x for x in ray.nodes() if x['Alive']]) < {n} and time.monotonic() < deadline:\n"
                 "    time.sleep(0.3)\n"
                 "print([x['NodeManagerAddress'] for x in ray.nodes() if x['Alive']])")
        proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=timeout + 60,
                              env={**_env(), "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"})
        assert proc.returncode == 0, proc.stderr[-2000:] + self.logs()
        assert proc.stdout.strip().splitlines()[-1] == str(["127.0.0.1"] * n), proc.stdout + self.logs()

    def listeners(self) -> list[str]:
        """``ADDRESS:PORT (process)`` of every TCP listener of the cluster's processes (from ``ss``)."""
        tree = {p.pid: p.name() for p in _tree([n.pid for n in self.nodes])}
        listing = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True, check=True).stdout
        found = []
        for line in listing.splitlines():
            pids = {int(p) for p in re.findall(r"pid=(\d+)", line)} & set(tree)
            if pids:
                found.append(f"{line.split()[3]} ({tree[min(pids)]})")
        return found

    def logs(self) -> str:
        return "".join(f"\n--- {p.name}\n{p.read_text()[-1500:]}" for p in Path(self.temp).glob("*.log"))

    def stop(self) -> None:
        import psutil

        procs = _tree([n.pid for n in self.nodes])
        for proc in procs:
            try:
                proc.terminate()
            except psutil.Error:
                pass
        _, alive = psutil.wait_procs(procs, timeout=10)
        for proc in alive:
            try:
                proc.kill()
            except psutil.Error:
                pass
        psutil.wait_procs(alive, timeout=10)
        for node in self.nodes:
            node.wait(timeout=10)
        shutil.rmtree(self.temp, ignore_errors=True)


def _is_loopback(local: str) -> bool:
    host = local.split(" ")[0].rsplit(":", 1)[0].strip("[]")
    return host in ("::1", "::ffff:127.0.0.1") or host.startswith("127.")


def _sweep(out: Path, *backend: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "impedance_gym.cli", "sweep", "ButtonPress-v0", "--param", "stiffness",
                           "--values", "200,400", "--episodes", "1", "--max-steps", "50", "--seed", "5", "--out",
                           str(out), "--no-plot", "--no-progress", *backend],
                          capture_output=True, text=True, timeout=240, env=_env())


@pytest.mark.slow
def test_two_node_loopback_ray_cluster_gives_the_local_results(tmp_path):
    """Two short runs and a small sweep on a two-node Ray cluster (127.0.0.1 only), each equal to the local
    backend's: the same final parameters and evaluations, the same sweep rows."""
    pytest.importorskip("ray", reason="ray is not installed (pip install 'impedance-gym[ray]')")
    import pandas as pd

    cluster = LoopbackCluster()
    local = subprocess.Popen([sys.executable, str(BASELINES / "run_matrix.py"), *TINY_MATRIX, "--seeds", "0,1",
                              "--steps-scale", SCALE_512, "--runs-dir", str(tmp_path / "local"), "--backend", "local",
                              "--jobs", "1"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             env=_env(), cwd=ROOT)  # the local side meanwhile, one run at a time
    try:
        cluster.start()
        if shutil.which("ss"):  # iproute2; without it the cluster is still on 127.0.0.1, just not checked
            listening = cluster.listeners()
            assert any("gcs_server" in item for item in listening), listening  # the check sees the cluster
            exposed = [item for item in listening if not _is_loopback(item)]
            assert not exposed, f"the test cluster listens beyond loopback: {exposed}"
            print(f"two-node cluster at {cluster.address}: {len(listening)} listeners, all on loopback: {listening}")
        proc = _matrix_cli(*TINY_MATRIX, "--seeds", "0,1", "--steps-scale", SCALE_512, "--runs-dir",
                           str(tmp_path / "ray"), "--backend", "ray", "--ray-address", cluster.address)
        assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:] + cluster.logs()
        ray_sweep = _sweep(tmp_path / "sweep_ray", "--backend", "ray", "--ray-address", cluster.address)
        assert ray_sweep.returncode == 0, ray_sweep.stderr[-3000:] + cluster.logs()
    finally:
        cluster.stop()
        local_out = local.communicate(timeout=240)[0]
    assert local.returncode == 0, local_out[-3000:]
    status = json.loads((tmp_path / "ray" / run_matrix.STATUS_FILE).read_text())["runs"]
    assert [r["status"] for r in status] == ["finished", "finished"]
    assert len({r["node"] for r in status}) == 2, status  # one run per node: both nodes trained
    for seed in (0, 1):
        name = f"ButtonPress-v0_goal_delta_s{seed}"
        a, b = tmp_path / "local" / name, tmp_path / "ray" / name
        assert json.loads((b / train_ppo.RUN_FILE).read_text())["num_timesteps"] == 512
        assert _same_params(a / "final_model.zip", b / "final_model.zip"), name
        ea, eb = np.load(a / "eval" / "evaluations.npz"), np.load(b / "eval" / "evaluations.npz")
        assert ea["timesteps"].tolist() == [256, 512]
        np.testing.assert_array_equal(ea["results"], eb["results"])
    assert not _same_params(tmp_path / "ray" / "ButtonPress-v0_goal_delta_s0" / "final_model.zip",
                            tmp_path / "ray" / "ButtonPress-v0_goal_delta_s1" / "final_model.zip")  # can fail

    local_sweep = _sweep(tmp_path / "sweep_local", "--backend", "local", "--workers", "2")
    assert local_sweep.returncode == 0, local_sweep.stderr[-3000:]
    metrics = ["is_success", "time_to_success", "steps", "peak_force", "max_torque_ratio", "energy", "return",
               "env_stiffness", "button_max_travel"]
    keys = ["policy", "stiffness", "episode", "seed"]
    rows = [pd.read_parquet(tmp_path / d / "results.parquet").sort_values(keys).reset_index(drop=True)
            for d in ("sweep_local", "sweep_ray")]
    assert len(rows[0]) == 4 and rows[0]["error"].isna().all() and rows[1]["error"].isna().all()
    pd.testing.assert_frame_equal(rows[0][keys + metrics], rows[1][keys + metrics])


def test_a_run_folder_from_before_run_json_counts_as_finished_and_is_never_overwritten(tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    (out / "run_config.json").write_text(json.dumps({"env": "ButtonPress-v0", "action_mode": "goal_delta"}))
    (out / "timing.json").write_text(json.dumps({"timesteps": 1000, "wall_s": 1.0, "steps_per_s": 1000.0}))
    (out / "final_model.zip").write_bytes(b"an older run's model")
    assert train_ppo.is_finished(out, 1000) and not train_ppo.is_finished(out, 2000)
    with pytest.raises(SystemExit, match="older train_ppo.py"):  # more steps asked: refused, not restarted
        train_ppo.main(["--total-timesteps", "2000", "--out", str(out), "--verbose", "0", "--override", TINY])
    assert (out / "final_model.zip").read_bytes() == b"an older run's model"
    assert not (out / train_ppo.RUN_FILE).exists()


@pytest.mark.slow
def test_the_matrix_with_a_ray_address_where_no_cluster_answers_exits_2(tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'impedance-gym[ray]')")
    proc = _matrix_cli(*TINY_MATRIX, "--seeds", "0", "--steps-scale", SCALE_512, "--runs-dir", str(tmp_path / "r"),
                       "--backend", "ray", "--ray-address", "127.0.0.1:1", timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr[-2000:]
    assert "run_matrix.py: error: --ray-address 127.0.0.1:1" in proc.stderr
    assert not (tmp_path / "r" / "ButtonPress-v0_goal_delta_s0").exists()  # nothing was started


def test_sigterm_stops_the_local_matrix_without_starting_queued_runs(tmp_path):
    """SIGTERM to the driver: the running run saves and stops, no queued run starts (the pool's replacement
    worker for ``max_tasks_per_child`` used to take the next queued run), and the driver exits."""
    import signal
    import time

    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, str(BASELINES / "run_matrix.py"), *TINY_MATRIX, "--seeds", "0,1,2",
                             "--jobs", "1", "--steps-scale", str(200_000 / 400_000), "--runs-dir", str(runs),
                             "--backend", "local"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), cwd=ROOT)
    first = runs / "ButtonPress-v0_goal_delta_s0" / "run.json"  # written just before training starts
    deadline = time.monotonic() + 120
    while not first.is_file() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert first.is_file(), "the first run never started"
    time.sleep(2.0)  # into training (its SIGTERM handler is set just before learn)
    proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError("the matrix did not exit within 60 s of SIGTERM") from None
    assert proc.returncode != 0
    run = json.loads((runs / "ButtonPress-v0_goal_delta_s0" / "run.json").read_text())
    assert run["status"] == "stopped", err[-2000:]
    time.sleep(1.0)  # a replacement worker that had started a run would have made its folder by now
    assert not (runs / "ButtonPress-v0_goal_delta_s1").exists() and not (runs / "ButtonPress-v0_goal_delta_s2").exists()
