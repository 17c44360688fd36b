"""The PPO baselines (baselines/): SB3's env checker on every env and action mode, and a PPO smoke run.

Needs the ``[rl]`` extra (torch, stable-baselines3); the whole file is skipped without it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

_NEEDS = "the PPO baselines need the [rl] extra (torch, stable-baselines3): pip install '.[rl]'"
pytest.importorskip("torch", reason=_NEEDS)
pytest.importorskip("stable_baselines3", reason=_NEEDS)

import gymnasium  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402

import impedance_gym  # noqa: E402, F401
from impedance_gym import ENV_IDS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
ACTION_MODES = ("goal_delta", "goal_absolute", "variable_impedance")
sys.path.insert(0, str(BASELINES))

import evaluate_policy  # noqa: E402
import summarize_runs  # noqa: E402
import train_ppo  # noqa: E402


@pytest.mark.parametrize("mode", ACTION_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id, mode, recwarn):
    env = gymnasium.make(env_id, action_mode=mode)  # as gymnasium.make gives it (TimeLimit etc.)
    try:
        check_env(env, warn=True)
    finally:
        env.close()
    sb3 = [str(w.message) for w in recwarn if "stable_baselines3" in (w.filename or "")]
    assert not sb3, sb3


@pytest.mark.parametrize("mode", ACTION_MODES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_config_file_per_task_and_mode(env_id, mode):
    config = train_ppo.load_config(env_id, mode)
    ppo_kwargs = {k: v for k, v in config.items() if k not in train_ppo.RUN_KEYS}
    assert {"n_steps", "batch_size", "learning_rate", "gamma"} <= set(ppo_kwargs)
    import inspect

    from stable_baselines3 import PPO

    unknown = set(ppo_kwargs) - set(inspect.signature(PPO.__init__).parameters)
    assert not unknown, f"not PPO arguments: {unknown}"


def test_cli_help():
    for script in ("train_ppo.py", "evaluate_policy.py"):
        out = subprocess.run([sys.executable, str(BASELINES / script), "--help"], capture_output=True, text=True,
                             timeout=60, check=True)
        assert "--stiffness" in out.stdout
        if script == "evaluate_policy.py":  # the loading risk is stated where the user picks the files
            text = " ".join(out.stdout.split())
            assert "--vecnormalize PATH" in text and "executes code" in text and "trusted source" in text


class _Trap:
    """Unpickling it creates ``path`` (a directory): proof that a pickle was loaded."""

    def __init__(self, path: Path):
        self.path = path

    def __reduce__(self):
        import os

        return os.mkdir, (str(self.path),)


def _saved_stats(path: Path, steps: int):
    """A VecNormalize with its own observation statistics (``steps`` random steps), saved as train_ppo.py does."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gymnasium.make("ButtonPress-v0")]))
    venv.seed(steps)
    venv.reset()
    rng = np.random.default_rng(steps)
    for _ in range(steps):
        venv.step(rng.uniform(-1, 1, (1, 6)).astype(np.float32))
    venv.save(str(path))
    venv.close()
    return venv


def test_statistics_are_never_read_from_the_models_parent_folder(tmp_path):
    """A vecnormalize.pkl in the folder above the model is not unpickled (it used to be, silently)."""
    import pickle

    sentinel = tmp_path / "pickle_was_loaded"
    (tmp_path / "vecnormalize.pkl").write_bytes(pickle.dumps(_Trap(sentinel)))
    model = tmp_path / "checkpoints" / "ppo_1000_steps.zip"  # only the path is used: nothing else is loaded
    model.parent.mkdir()
    obs = np.arange(47, dtype=np.float32)
    assert evaluate_policy.vecnormalize_file(str(model)) is None
    np.testing.assert_array_equal(evaluate_policy.observation_normalizer(str(model))(obs), obs)
    assert not sentinel.exists()
    # the trap itself works: loaded explicitly, it fires (so the check above can fail)
    with pytest.raises(AttributeError):  # what it unpickles to (None) is no VecNormalize
        evaluate_policy.observation_normalizer(str(model), str(tmp_path / "vecnormalize.pkl"))
    assert sentinel.is_dir()


def test_statistics_from_the_models_own_folder_or_an_explicit_path(tmp_path):
    obs, _ = gymnasium.make("ButtonPress-v0").reset(seed=3)
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    final_stats = _saved_stats(run / "vecnormalize.pkl", 3)
    ckpt_stats = _saved_stats(run / "checkpoints" / "ppo_vecnormalize_1000_steps.pkl", 6)
    elsewhere = _saved_stats(tmp_path / "other.pkl", 9)
    outputs = [s.normalize_obs(obs) for s in (final_stats, ckpt_stats, elsewhere)]
    assert not np.allclose(outputs[0], outputs[1]) and not np.allclose(outputs[1], outputs[2])  # tell them apart
    # beside best_model.zip / final_model.zip: the run's vecnormalize.pkl
    assert evaluate_policy.vecnormalize_file(str(run / "final_model.zip")) == run / "vecnormalize.pkl"
    np.testing.assert_array_equal(evaluate_policy.observation_normalizer(str(run / "final_model.zip"))(obs),
                                  final_stats.normalize_obs(obs))
    # a checkpoint: its own statistics beside it (not the final ones in the folder above)
    ckpt = run / "checkpoints" / "ppo_1000_steps.zip"
    assert evaluate_policy.vecnormalize_file(str(ckpt)) == run / "checkpoints" / "ppo_vecnormalize_1000_steps.pkl"
    np.testing.assert_array_equal(evaluate_policy.observation_normalizer(str(ckpt))(obs),
                                  ckpt_stats.normalize_obs(obs))
    # a checkpoint without its own statistics gets none (the parent's are not used)
    assert evaluate_policy.vecnormalize_file(str(run / "checkpoints" / "ppo_2000_steps.zip")) is None
    # --vecnormalize PATH wins
    explicit = evaluate_policy.observation_normalizer(str(ckpt), str(tmp_path / "other.pkl"))
    np.testing.assert_array_equal(explicit(obs), elsewhere.normalize_obs(obs))
    with pytest.raises(SystemExit, match="--vecnormalize: no such file"):
        evaluate_policy.vecnormalize_file(str(ckpt), str(tmp_path / "missing.pkl"))
    with pytest.raises(SystemExit, match="--vecnormalize needs --model"):
        evaluate_policy.main(["--vecnormalize", str(tmp_path / "other.pkl"), "--episodes", "1"])


def test_ppo_smoke_train_save_load_evaluate(tmp_path):
    out = tmp_path / "run"
    final = train_ppo.main([
        "--env", "ButtonPress-v0", "--action-mode", "goal_delta", "--stiffness", "100", "800",
        "--total-timesteps", "2000", "--seed", "0", "--n-envs", "2", "--out", str(out),
        "--eval-freq", "1000", "--n-eval-episodes", "2", "--checkpoint-freq", "1000", "--verbose", "0",
        "--override", json.dumps({"n_steps": 128, "batch_size": 64, "n_epochs": 2, "vec_env": "dummy",
                                  "warm_start": None}),
    ])
    assert final.is_file()
    assert (out / "progress.csv").is_file()
    assert list((out / "checkpoints").glob("ppo_*_steps.zip"))
    assert list((out / "monitor").glob("*.monitor.csv"))
    run = json.loads((out / "run_config.json").read_text())
    assert run["env_kwargs"]["stiffness"] == [100.0, 800.0]
    assert run["normalize"] is True and run["vec_env"] == "dummy"
    # EvalCallback saw info["is_success"]: it records the success of every evaluation episode
    evals = np.load(out / "eval" / "evaluations.npz")
    assert "successes" in evals.files
    assert evals["successes"].shape == (2, 2)  # 2 evaluations (1000, 2000 steps) x 2 episodes
    assert "eval/success_rate" in (out / "progress.csv").read_text().splitlines()[0]
    monitor = next((out / "monitor").glob("*.monitor.csv")).read_text().splitlines()
    assert "is_success" in monitor[1]

    from stable_baselines3 import PPO

    model = PPO.load(final, device="cpu")
    obs, _ = gymnasium.make("ButtonPress-v0").reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (6,)

    csv_path = tmp_path / "eval.csv"
    rows = evaluate_policy.main(["--model", str(final), "--stiffness-values", "50,1600", "--episodes", "1",
                                 "--policies", "moving-goal", "--out", str(csv_path)])
    assert [(r["policy"], r["stiffness"]) for r in rows] == [
        ("ppo", 50.0), ("ppo", 1600.0), ("moving-goal", 50.0), ("moving-goal", 1600.0)]
    header = csv_path.read_text().splitlines()[0].split(",")
    assert {"success_rate", "max_peak_force", "max_torque_ratio", "mean_progress", "grasp_rate"} <= set(header)
    assert all(0.0 <= r["success_rate"] <= 1.0 for r in rows)
    for r in rows:  # progress = max travel / full travel: a success pressed >= 95 %; the button has no grasp
        assert r["grasp_rate"] is None and 0.0 <= r["mean_progress"] <= 1.0
        if r["success_rate"] == 1.0:
            assert r["mean_progress"] >= 0.95


def test_saved_observation_statistics_are_applied_at_evaluation(tmp_path):
    """evaluate_policy normalises observations exactly as the training VecNormalize did (vecnormalize.pkl)."""
    out = tmp_path / "run"
    final = train_ppo.main([
        "--env", "ButtonPress-v0", "--total-timesteps", "512", "--n-envs", "2", "--out", str(out),
        "--eval-freq", "100000", "--checkpoint-freq", "100000", "--verbose", "0",
        "--override", json.dumps({"n_steps": 128, "batch_size": 64, "n_epochs": 1, "vec_env": "dummy",
                                  "warm_start": None}),
    ])
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    stats = VecNormalize.load(str(out / train_ppo.VECNORMALIZE_FILE),
                              DummyVecEnv([lambda: gymnasium.make("ButtonPress-v0")]))
    assert stats.obs_rms.count > 512  # the statistics were updated during training
    obs, _ = gymnasium.make("ButtonPress-v0").reset(seed=3)
    normalise = evaluate_policy.observation_normalizer(str(final))
    np.testing.assert_array_equal(normalise(obs), stats.normalize_obs(obs))
    assert not np.allclose(normalise(obs), obs)
    # without the file the observation passes through unchanged
    (out / train_ppo.VECNORMALIZE_FILE).unlink()
    np.testing.assert_array_equal(evaluate_policy.observation_normalizer(str(final))(obs), obs)


def test_unknown_vec_env_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="vec_env must be one of"):
        train_ppo.main(["--total-timesteps", "64", "--out", str(tmp_path / "r"), "--verbose", "0",
                        "--override", json.dumps({"vec_env": "threads"})])


def _fake_run(folder: Path, mode: str, seed: int, successes: list[float]) -> None:
    """A run directory as train_ppo.py leaves it, with a known evaluation curve and a 1000 steps/s clock."""
    (folder / "eval").mkdir(parents=True)
    steps = np.arange(1, len(successes) + 1) * 10_000
    np.savez(folder / "eval" / "evaluations.npz", timesteps=steps, results=np.zeros((len(steps), 4)),
             ep_lengths=np.ones((len(steps), 4)),
             successes=np.array([[1.0] * round(4 * s) + [0.0] * (4 - round(4 * s)) for s in successes]))
    logged = np.arange(0, steps[-1] + 1, 2_000)
    lines = ["time/total_timesteps,time/time_elapsed"] + [f"{t},{t / 1000}" for t in logged]
    (folder / "progress.csv").write_text("\n".join(lines) + "\n")
    (folder / "timing.json").write_text(json.dumps({"timesteps": int(steps[-1]), "wall_s": steps[-1] / 1000,
                                                    "steps_per_s": 1000.0}))
    (folder / "run_config.json").write_text(json.dumps({
        "env": "ButtonPress-v0", "action_mode": mode, "seed": seed, "n_envs": 2,
        "env_kwargs": {"stiffness": [100.0, 800.0]}}))


def test_summary_steps_and_wall_clock_to_threshold(tmp_path):
    _fake_run(tmp_path / "a", "goal_delta", 0, [0.0, 0.5, 0.75, 1.0, 0.75])
    _fake_run(tmp_path / "b", "goal_delta", 1, [0.0, 0.0, 0.0, 0.25, 1.0])
    _fake_run(tmp_path / "c", "goal_absolute", 0, [0.0, 0.25, 0.5])
    a = summarize_runs.load_run(tmp_path / "a", 0.8)
    assert a["steps_to_threshold"] == 40_000 and a["wall_s_to_threshold"] == pytest.approx(40.0)
    assert a["final_success"] == 0.75 and a["best_success"] == 1.0
    c = summarize_runs.load_run(tmp_path / "c", 0.8)
    assert np.isnan(c["steps_to_threshold"]) and np.isnan(c["wall_s_to_threshold"])
    text = summarize_runs.main(["--runs", str(tmp_path), "--out", str(tmp_path / "out")])
    rows = {line.split("|")[2].strip(): line for line in text.splitlines() if line.startswith("| ButtonPress")}
    # goal_delta: final 0.75 and 1.0 -> 0.88 +- 0.12; 80 % at 40k and 50k steps -> 0.04 - 0.05 M; 2 of 2 runs
    assert "0.88 ± 0.12" in rows["goal_delta"] and "0.04 ± 0.01 M" in rows["goal_delta"]
    assert rows["goal_delta"].rstrip().endswith("2/2 |")
    assert "not reached" in rows["goal_absolute"] and rows["goal_absolute"].rstrip().endswith("0/1 |")
    assert (tmp_path / "out" / "learning_curves_ButtonPress-v0.png").stat().st_size > 0
    assert (tmp_path / "out" / "runs.csv").is_file() and (tmp_path / "out" / "summary.csv").is_file()


def test_a_later_stage_counts_its_env_steps_and_wall_clock_from_the_first_stages_start(tmp_path):
    """A run that started from a trained model (init_from, the door's second stage) reports the budget of both
    stages and its curve and time to threshold from the first stage's start."""
    _fake_run(tmp_path / "first", "goal_delta", 0, [0.0, 0.5])  # 20 k env steps, 20 s
    (tmp_path / "first" / "run.json").write_text(json.dumps({"status": "finished", "num_timesteps": 20_000}))
    _fake_run(tmp_path / "second", "goal_delta", 0, [0.5, 0.5, 1.0])
    cfg = json.loads((tmp_path / "second" / "run_config.json").read_text())
    cfg["init_from"] = {"folder": str(tmp_path / "first"), "steps": 10_000, "sha256": "0" * 64}
    (tmp_path / "second" / "run_config.json").write_text(json.dumps(cfg))
    second = summarize_runs.load_run(tmp_path / "second", 0.8)
    assert second["timesteps"] == 30_000 + 20_000 and second["earlier_stages_timesteps"] == 20_000
    assert second["steps_to_threshold"] == 30_000 + 20_000  # the first stage's curve in front of the second's
    assert second["curve_steps"].tolist() == [10_000, 20_000, 30_000, 40_000, 50_000]
    assert second["curve_success"].tolist() == [0.0, 0.5, 0.5, 0.5, 1.0] and second["best_success"] == 1.0
    assert second["wall_s_to_threshold"] == pytest.approx(30.0 + 20.0) and second["wall_s"] == pytest.approx(50.0)
    cfg["init_from"]["folder"] = str(tmp_path / "gone")  # not at hand: the run's own budget
    (tmp_path / "second" / "run_config.json").write_text(json.dumps(cfg))
    assert summarize_runs.load_run(tmp_path / "second", 0.8)["timesteps"] == 30_000


def test_summary_takes_runs_it_lacks_from_another_folder(tmp_path):
    """--also-runs: a run missing under --runs comes from an exported folder, even one saved without its learning
    curve (no curve: NaN success and times); a run under --runs wins over its exported copy."""
    _fake_run(tmp_path / "runs" / "a", "goal_delta", 0, [0.0, 1.0])
    _fake_run(tmp_path / "models" / "a", "goal_delta", 0, [0.0, 0.0])  # the exported copy of run a: ignored
    _fake_run(tmp_path / "models" / "c", "goal_absolute", 0, [1.0])
    (tmp_path / "models" / "c" / "eval" / "evaluations.npz").unlink()
    (tmp_path / "models" / "c" / "progress.csv").unlink()
    summarize_runs.main(["--runs", str(tmp_path / "runs"), "--also-runs", str(tmp_path / "models"),
                         "--out", str(tmp_path / "out")])
    import pandas as pd

    table = pd.read_csv(tmp_path / "out" / "runs.csv").set_index("run")
    assert sorted(table.index) == ["a", "c"]
    assert table.loc["a", "final_success"] == 1.0  # from runs/, not models/
    assert np.isnan(table.loc["c", "final_success"]) and np.isnan(table.loc["c", "steps_to_threshold"])
    assert table.loc["c", "timesteps"] == 10_000


def test_held_out_figure_is_redrawn_from_the_results_tables_alone(tmp_path):
    """--replot-held-out needs only held_out.csv and runs.csv (no model, no episode); the PPO modes are drawn
    side by side as mean and min..max bars, without translucent bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    rows = [{"env": "KnobTurn-v0", "action_mode": mode, "seed": float(seed), "policy": "ppo", "stiffness": k,
             "episodes": 4, "success_rate": 0.25 * seed} for mode in ("goal_delta", "goal_absolute")
            for seed in (0, 1, 2) for k in (2.0, 10.0)]  # fmt: skip
    rows += [{"env": "KnobTurn-v0", "action_mode": "goal_delta", "seed": None, "policy": "moving-goal",
              "stiffness": k, "episodes": 4, "success_rate": 1.0} for k in (2.0, 10.0)]  # fmt: skip
    import pandas as pd

    pd.DataFrame(rows).to_csv(tmp_path / "held_out.csv", index=False)
    pd.DataFrame([{"run": "r", "env": "KnobTurn-v0", "action_mode": "goal_delta", "seed": 0,
                   "stiffness": "[2.0, 10.0]"}]).to_csv(tmp_path / "runs.csv", index=False)  # fmt: skip
    drawn = {}
    original = summarize_runs.finish_success_plot

    def keep(fig, ax, *args, **kwargs):
        drawn["ax"] = ax
        drawn["labels"] = ax.get_legend_handles_labels()[1]
        drawn["xlabel"] = kwargs.get("xlabel", args[0])
        drawn["bands"] = [c for c in ax.collections if isinstance(c, PolyCollection)]
        drawn["x"] = [c.lines[0].get_xdata() for c in ax.containers if c.get_label().startswith("PPO")]
        return original(fig, ax, *args, **kwargs)

    summarize_runs.finish_success_plot, saved = keep, summarize_runs.finish_success_plot
    try:
        text = summarize_runs.main(["--out", str(tmp_path), "--replot-held-out"])
    finally:
        summarize_runs.finish_success_plot = saved
    png = tmp_path / "held_out_KnobTurn-v0.png"
    assert str(png) in text and png.read_bytes().startswith(b"\x89PNG") and b"Matplotlib" not in png.read_bytes()
    assert sorted(drawn["labels"]) == ["PPO goal_absolute", "PPO goal_delta", "PPO training range\n2-10 (sampled "
                                       "per episode)", "scripted moving goal"]  # only what is drawn
    assert "(N m/rad)" in drawn["xlabel"]
    assert drawn["bands"] == []  # the seeds' spread is a bar, not a band
    delta, absolute = drawn["x"]
    assert np.all(delta < [2.0, 10.0]) and np.all(absolute > delta)  # side by side at each stiffness
    plt.close("all")
