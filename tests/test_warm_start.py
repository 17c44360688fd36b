"""The behaviour-cloning warm start of the PPO baselines (baselines/warm_start.py) and the plain evaluation env.

Needs the ``[rl]`` extra; skipped without it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

_NEEDS = "the PPO baselines need the [rl] extra (torch, stable-baselines3): pip install '.[rl]'"
pytest.importorskip("torch", reason=_NEEDS)
pytest.importorskip("stable_baselines3", reason=_NEEDS)

import gymnasium  # noqa: E402
import mujoco  # noqa: E402

import impedance_gym  # noqa: E402, F401
from impedance_gym.evaluation.episodes import run_episode  # noqa: E402
from impedance_gym.observations import OBS  # noqa: E402
from impedance_gym.policies import make_policy  # noqa: E402
from impedance_gym.policies.button import ButtonObservation  # noqa: E402
from impedance_gym.tasks.button import BUTTON_OBS  # noqa: E402

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
sys.path.insert(0, str(BASELINES))

import evaluate_policy  # noqa: E402
import teachers  # noqa: E402
import train_ppo  # noqa: E402
import warm_start  # noqa: E402

SMALL = {"episodes": 3, "epochs": 40, "dagger_rounds": 1, "dagger_episodes": 1, "noise": 0.0}
PPO_SMALL = {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "vec_env": "dummy"}


def test_settings_are_checked():
    assert warm_start.settings(True) == warm_start.DEFAULTS
    assert warm_start.settings({"episodes": 5})["episodes"] == 5
    for bad, match in (({"episode": 5}, "unknown keys"), ({"episodes": 0}, ">= 1"), ({"epochs": 1.5}, "integer"),
                       ({"dagger_rounds": True}, "integer"), ({"noise": 2.0}, "noise"), ({"noise": "x"}, "noise"),
                       ({"env_kwargs": [0.01]}, "env_kwargs")):
        with pytest.raises(SystemExit, match=match):
            warm_start.settings(bad)


def test_a_noiseless_demonstration_is_the_scripted_episode():
    """Script acting, no noise: the recorded episode is the script's own (same actions, same length)."""
    env = gymnasium.make("ButtonPress-v0", stiffness=300.0)
    try:
        demo = warm_start.rollout(env, make_policy("moving-goal", env), seed=11)
        reference = run_episode(env, make_policy("moving-goal", env), 11, record=True)
    finally:
        env.close()
    assert demo["success"] and reference.is_success
    assert len(demo["rewards"]) == reference.steps == len(demo["obs"]) == len(demo["actions"])
    np.testing.assert_allclose(demo["rewards"].sum(), reference.episode_return, rtol=1e-12)


def test_dart_noise_perturbs_the_driving_action_but_not_the_labels():
    env = gymnasium.make("ButtonPress-v0", stiffness=300.0)
    try:
        clean = warm_start.rollout(env, make_policy("moving-goal", env), seed=11)
        noisy = warm_start.rollout(env, make_policy("moving-goal", env), seed=11, noise=0.3,
                                   rng=np.random.default_rng(0))
        # relabel the noisy episode's observations with a fresh script fed the same observations: same labels
        expert = make_policy("moving-goal", env)
        obs, info = env.reset(seed=11)
        assert np.array_equal(obs, noisy["obs"][0])
    finally:
        env.close()
    assert not np.array_equal(clean["obs"][5:10], noisy["obs"][5:10])  # the noise moved the arm
    assert np.all(np.abs(noisy["actions"]) <= 1.0)
    np.testing.assert_array_equal(noisy["actions"][0], np.clip(expert(noisy["obs"][0], info), -1, 1))


def test_behaviour_cloning_fits_the_script_and_counts_its_steps(tmp_path):
    """A fresh PPO's mean action moves onto the script's labels; the VecNormalize statistics start from the
    demonstrations; every demonstration step is counted; warm_start.json records it."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    kwargs = {"stiffness": (100.0, 800.0)}
    venv = VecNormalize(make_vec_env("ButtonPress-v0", n_envs=1, env_kwargs=kwargs, vec_env_cls=DummyVecEnv))
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=64, batch_size=64,
                policy_kwargs={"net_arch": [64, 64]})
    env = gymnasium.make("ButtonPress-v0", **kwargs)
    demos = [warm_start.rollout(env, make_policy("moving-goal", env), seed=warm_start.DEMO_SEED_BASE + i)
             for i in range(SMALL["episodes"])]
    env.close()

    def mse() -> float:
        with torch.no_grad():
            obs = np.concatenate([venv.normalize_obs(d["obs"]) for d in demos]).astype(np.float32)
            mean = model.policy.get_distribution(torch.as_tensor(obs)).distribution.mean.numpy()
        return float(np.mean((mean - np.concatenate([d["actions"] for d in demos])) ** 2))

    steps = warm_start.warm_start(model, venv, "ButtonPress-v0", kwargs, SMALL, seed=0, out=tmp_path)
    record = json.loads((tmp_path / "warm_start.json").read_text())
    demo_steps = sum(len(d["rewards"]) for d in demos)
    assert record["rounds"][0]["steps"] == demo_steps  # the same seeds: the same demonstrations
    assert steps == record["steps"] == demo_steps + record["rounds"][1]["steps"]
    assert record["rounds"][1]["driver"] == "network" and record["rounds"][0]["success"] == 1.0
    assert venv.obs_rms.count == pytest.approx(demo_steps + 1e-4)  # the statistics of the demonstrations only
    # the fit: far closer to the labels than an untrained network (whose mean actions are ~0)
    untrained = float(np.mean(np.concatenate([d["actions"] for d in demos]) ** 2))
    assert mse() < 0.2 * untrained
    venv.close()


def test_train_ppo_runs_the_warm_start_inside_the_budget(tmp_path):
    out = tmp_path / "run"
    train_ppo.main(["--env", "ButtonPress-v0", "--stiffness", "100", "800", "--total-timesteps", "1500",
                    "--n-envs", "2", "--out", str(out), "--eval-freq", "100000", "--checkpoint-freq", "100000",
                    "--verbose", "0", "--override", json.dumps({**PPO_SMALL, "warm_start": {"episodes": 2,
                                                                                           "epochs": 2}})])
    demo = json.loads((out / "warm_start.json").read_text())["steps"]
    run = json.loads((out / "run.json").read_text())
    assert 0 < demo < 1500
    assert run["status"] == "finished" and 1500 <= run["num_timesteps"] < 1500 + 128  # demonstrations included
    assert json.loads((out / "run_config.json").read_text())["warm_start"] == {"episodes": 2, "epochs": 2}


def test_evaluation_runs_the_plain_registered_env(tmp_path, monkeypatch):
    """A model trained with the safety costs in its reward is evaluated on the registered env: only the action
    mode and the held-out value are passed to gymnasium.make."""
    out = tmp_path / "run"
    final = train_ppo.main(["--env", "ButtonPress-v0", "--stiffness", "100", "800", "--total-timesteps", "128",
                            "--n-envs", "2", "--out", str(out), "--eval-freq", "100000", "--checkpoint-freq",
                            "100000", "--verbose", "0", "--override", json.dumps(
                                {**PPO_SMALL, "warm_start": None,
                                 "env_kwargs": {"force_penalty": 1.0, "torque_penalty": 2.0}})])
    assert json.loads((out / "run_config.json").read_text())["env_kwargs"]["force_penalty"] == 1.0
    made = []
    real_make = gymnasium.make

    def recording_make(env_id, **kwargs):
        made.append((env_id, kwargs))
        return real_make(env_id, **kwargs)

    monkeypatch.setattr(gymnasium, "make", recording_make)
    evaluate_policy.main(["--model", str(final), "--stiffness-values", "50,1600", "--episodes", "1",
                          "--policies", "moving-goal"])
    assert made == [("ButtonPress-v0", {"action_mode": "goal_delta", "stiffness": k}) for k in (50.0, 1600.0)] * 2
    env = real_make(made[0][0], **made[0][1])
    assert env.unwrapped.force_penalty == 0.0 and env.unwrapped.torque_penalty == 0.0  # the registered defaults
    env.close()
    with pytest.raises(SystemExit, match="env-kwargs"):
        evaluate_policy.main(["--model", str(final), "--episodes", "1", "--env-kwargs", '{"stiffness": 5}'])


def _beside_plain(env, seed: int, costs) -> int:
    """The moving-goal script drives ``env`` (a cost wrapper on ButtonPress-v0 at 400 N/m) and a plain env on the
    same actions; every step, ``costs(info, sim)`` gives the expected {info key: cost}: each must be in info and
    the reward must be the plain one less their sum. Returns the number of steps with a cost charged."""
    plain = gymnasium.make("ButtonPress-v0", stiffness=400.0)
    try:
        policy = make_policy("moving-goal", plain)
        (obs, info), _ = env.reset(seed=seed), plain.reset(seed=seed)
        charged = 0
        for _ in range(300):
            action = policy(obs, info)
            obs, reward, term, trunc, info = env.step(action)
            _, plain_reward, *_ = plain.step(action)
            expected = costs(env.unwrapped.sim)
            for key, cost in expected.items():
                assert info[key] == pytest.approx(cost, abs=1e-12)
            assert reward == pytest.approx(plain_reward - sum(expected.values()), abs=1e-12)  # same episode, less
            charged += sum(expected.values()) > 0
            if term or trunc:
                break
        return charged
    finally:
        env.close()
        plain.close()


def test_contact_force_cost_wrapper_charges_the_steps_peak_force():
    import wrappers

    env = wrappers.ContactForceCost(gymnasium.make("ButtonPress-v0", stiffness=400.0), threshold=0.5, scale=2.0,
                                    weight=10.0)
    charged = _beside_plain(env, 3, lambda sim: {
        "reward_contact_force": 10.0 * min(1.0, max(0.0, sim.step_peak_force - 0.5) / 2.0)})
    assert charged > 0  # the press pushes more than 0.5 N
    for bad in ({"threshold": 1.0}, {"threshold": 1, "scale": 0, "weight": 1}, {"threshold": -1, "scale": 1,
                                                                                  "weight": 1}):
        with pytest.raises(SystemExit, match="force_cost"):
            wrappers.check_force_cost(bad)


def test_torque_ratio_cost_charges_the_steps_torque_ratio_on_top_of_the_force_cost():
    import wrappers

    force, torque = {"threshold": 0.5, "scale": 2.0, "weight": 1.0}, {"threshold": 0.8, "scale": 0.1, "weight": 3.0}
    env = wrappers.training_wrapper(force, torque)(gymnasium.make("ButtonPress-v0", stiffness=400.0))
    assert isinstance(env, wrappers.TorqueRatioCost) and isinstance(env.env, wrappers.ContactForceCost)
    charged_torque = []

    def costs(sim):
        t_cost = 3.0 * min(1.0, max(0.0, sim.step_torque_ratio - 0.8) / 0.1)
        charged_torque.append(t_cost > 0)
        return {"reward_contact_force": 1.0 * min(1.0, max(0.0, sim.step_peak_force - 0.5) / 2.0),
                "reward_torque_ratio": t_cost}

    _beside_plain(env, 4, costs)
    assert any(charged_torque)  # the script's press passes 0.8 of the peak torques
    plain = gymnasium.make("ButtonPress-v0", stiffness=400.0)
    assert wrappers.training_wrapper(None, None)(plain) is plain
    plain.close()
    with pytest.raises(SystemExit, match="torque_cost"):
        wrappers.check_force_cost({"threshold": 1.0}, "torque_cost")


def test_rank_env_kwargs_and_the_force_cost_reach_the_training_envs_only(tmp_path):
    """rank_env_kwargs and the cost wrappers reach the training envs; the warm start's own env_kwargs reach its
    demonstration envs only (15 mm buttons: the demonstrations press deeper than any training env's travel, and
    the training envs keep their 5 and 10 mm)."""
    from stable_baselines3.common.callbacks import BaseCallback

    seen = {}

    class Look(BaseCallback):
        def _on_training_start(self):
            seen["travel"] = [t.travel for t in self.training_env.get_attr("task")]
            seen["wrapped"] = self.training_env.env_is_wrapped(__import__("wrappers").ContactForceCost)
            seen["torque"] = self.training_env.env_is_wrapped(__import__("wrappers").TorqueRatioCost)

        def _on_step(self):
            return True

    out = tmp_path / "run"
    final = train_ppo.main(
        ["--env", "ButtonPress-v0", "--total-timesteps", "1500", "--n-envs", "4", "--out", str(out), "--eval-freq",
         "100000", "--checkpoint-freq", "100000", "--verbose", "0", "--override", json.dumps(
             {**PPO_SMALL, "warm_start": {"episodes": 2, "epochs": 1, "noise": 0.0, "env_kwargs": {"travel": 0.015}},
              "rank_env_kwargs": [{"travel": 0.005}, {"travel": 0.01}],
              "force_cost": {"threshold": 0.5, "scale": 2.0, "weight": 1.0},
              "torque_cost": {"threshold": 0.9, "scale": 0.1, "weight": 1.0}})], callbacks=[Look()])
    assert seen["travel"] == [0.005, 0.01, 0.005, 0.01] and seen["wrapped"] == [True] * 4
    assert seen["torque"] == [True] * 4
    record = json.loads((out / "warm_start.json").read_text())
    assert record["rounds"][0]["episodes"] == 2  # one demonstration in each travel variant, both at 15 mm
    assert record["rounds"][0]["success"] == 1.0 and record["settings"]["env_kwargs"] == {"travel": 0.015}
    demo_travel = np.load(out / warm_start.DEMOS_FILE)["obs"][:, BUTTON_OBS["button_travel"]]
    assert demo_travel.max() >= 0.95 * 0.015 > 0.01
    config = json.loads((out / "run_config.json").read_text())
    assert config["rank_env_kwargs"][1] == {"travel": 0.01} and config["force_cost"]["weight"] == 1.0
    assert config["torque_cost"]["threshold"] == 0.9
    rows = evaluate_policy.main(["--model", str(final), "--stiffness-values", "200", "--episodes", "1",
                                 "--policies", ""])
    assert rows[0]["policy"] == "ppo"


def test_action_change_cost_charges_the_step_to_step_change_of_the_goal_part(tmp_path):
    """The cost is weight * min(1, max(0, d - threshold) / scale), d the largest change of the action's first six
    elements from the step before (0 before an episode's first step, again after a reset); the reward is the plain
    env's less it, on the same actions."""
    import wrappers

    actions = [np.zeros(6), np.r_[0, 0, 0.5, 0, 0, 0], np.r_[0, 0, 0.5, 0, 0, 0], np.r_[0, 0, -0.5, 0, 0.3, 0],
               np.r_[0, 0, -0.5, 0, 0.3, 0] * 3]  # the last one is clipped to [-1, 1] first
    changes = [0.0, 0.5, 0.0, 1.0, 0.6]  # last: z clipped from -1.5 to -1 (0.5), rotation 0.3 -> 0.9 (0.6)
    env = wrappers.ActionChangeCost(gymnasium.make("ButtonPress-v0", stiffness=400.0), threshold=0.2, scale=0.5,
                                    weight=3.0)
    plain = gymnasium.make("ButtonPress-v0", stiffness=400.0)
    try:
        for episode in range(2):  # the second episode starts again from a goal at rest
            env.reset(seed=5 + episode), plain.reset(seed=5 + episode)
            for action, change in zip(actions, changes, strict=True):
                _, reward, *_, info = env.step(action)
                _, plain_reward, *_ = plain.step(action)
                cost = 3.0 * min(1.0, max(0.0, change - 0.2) / 0.5)
                assert info["reward_action_change"] == pytest.approx(cost, abs=1e-12)
                assert reward == pytest.approx(plain_reward - cost, abs=1e-12)
    finally:
        env.close()
        plain.close()
    assert {"action_cost"} <= set(train_ppo.RUN_KEYS)
    with pytest.raises(SystemExit, match="action_cost"):
        train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "500", "--out", str(tmp_path / "run"),
                        "--override", json.dumps({"action_cost": {"threshold": 0.2}})])
    assert not (tmp_path / "run").exists()  # refused before the run folder is written


@pytest.mark.parametrize("override, match", [
    ({"warm_start": {"episodes": 1, "env_kwargs": {"bogus": 1}}}, "bogus"),
    ({"rank_env_kwargs": [{"travel": 0.005}, {"travel": 0.5}]}, "travel"),
    ({"rank_env_kwargs": {"travel": 0.005}}, "list of objects"),
    ({"warm_start": {"episodes": 1, "policy": "moving-goal-typo"}}, "moving-goal-latch"),
])
def test_a_wrong_env_kwarg_of_any_variant_stops_the_run_before_its_folder_is_written(tmp_path, override, match):
    out = tmp_path / "run"
    with pytest.raises(SystemExit, match=match):
        train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "500", "--n-envs", "2", "--out", str(out),
                        "--verbose", "0", "--override", json.dumps({**PPO_SMALL, **override})])
    assert not out.exists()


# -- the BC anchor (warm_start.anchor_callback, config key bc_anchor) ----------------------------------------------
# the anchor's effect on its own: without the config's training cost wrappers (the button's torque_cost reshapes
# the reward PPO follows, and with it how far PPO drifts from the clone in 512 steps)
ANCHORED = {**PPO_SMALL, "warm_start": {"episodes": 2, "epochs": 2}, "bc_anchor": {"steps": 5}, "torque_cost": None,
            "force_cost": None}


def _anchor_run(tmp_path, name: str, extra: dict | None = None, steps: int = 512):
    out = tmp_path / name
    train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", str(steps), "--n-envs", "2", "--seed", "1",
                    "--out", str(out), "--eval-freq", "100000", "--n-eval-episodes", "1", "--checkpoint-freq",
                    "256", "--verbose", "0", "--override", json.dumps({**ANCHORED, **(extra or {})})])
    return out


def _demo_loss(model, out) -> float:
    """The warm start's BC loss (mean action against the script's labels) of ``model`` on the run's demonstrations."""
    import pickle

    import torch

    data = np.load(out / warm_start.DEMOS_FILE)
    with open(out / "vecnormalize.pkl", "rb") as fh:
        obs = pickle.load(fh).normalize_obs(data["obs"])
    with torch.no_grad():
        mean = model.policy.get_distribution(torch.as_tensor(obs, dtype=torch.float32)).distribution.mean
    return float(torch.mean((mean - torch.as_tensor(data["actions"], dtype=torch.float32)) ** 2))


def test_anchor_settings_are_checked():
    assert warm_start.anchor_settings(True) == warm_start.ANCHOR_DEFAULTS
    for bad in ({"decay": 1.5}, {"decay": 0}, {"steps": 0}, {"steps": 2.5}, {"learning_rate": True},
                {"batch_size": "x"}, {"lr": 1e-4}):
        with pytest.raises(SystemExit, match="bc_anchor"):
            warm_start.anchor_settings(bad)


def test_an_anchor_needs_a_warm_start_and_is_refused_before_any_env_step(tmp_path):
    with pytest.raises(SystemExit, match="needs a warm_start"):
        _anchor_run(tmp_path, "none", {"warm_start": None})
    with pytest.raises(SystemExit, match="bc_anchor: bad decay"):
        _anchor_run(tmp_path, "bad", {"bc_anchor": {"decay": 2.0}})
    assert not (tmp_path / "none" / "monitor").exists() and not (tmp_path / "bad" / warm_start.DEMOS_FILE).exists()


def test_the_anchor_keeps_ppo_near_the_demonstrations_and_follows_its_schedule(tmp_path):
    from stable_baselines3 import PPO

    # a large PPO step size pulls the policy off the clone; the anchor pulls it back towards the labels
    loose = {"learning_rate": 3e-3, "n_epochs": 4}
    free = _anchor_run(tmp_path, "free", {**loose, "bc_anchor": None})
    anchored = _anchor_run(tmp_path, "anchored", {**loose, "bc_anchor": {"steps": 20, "learning_rate": 1e-3}})
    assert (free / warm_start.DEMOS_FILE).read_bytes() == (anchored / warm_start.DEMOS_FILE).read_bytes()
    loss_free = _demo_loss(PPO.load(free / "final_model.zip", device="cpu"), free)
    loss_anchored = _demo_loss(PPO.load(anchored / "final_model.zip", device="cpu"), anchored)
    assert loss_anchored < 0.5 * loss_free
    # one row per PPO rollout (2 envs x 64 steps), the step size decaying by `decay` per rollout
    import csv

    with open(anchored / "progress.csv") as fh:
        rates = [float(r["bc_anchor/learning_rate"]) for r in csv.DictReader(fh) if r.get("bc_anchor/learning_rate")]
    assert rates == pytest.approx([1e-3, 0.99e-3])  # (512 - 258 warm-start steps) // 128: two rollouts
    assert json.loads((anchored / "run_config.json").read_text())["bc_anchor"] == {"steps": 20,
                                                                                    "learning_rate": 1e-3}


def test_a_resumed_anchored_run_continues_the_anchor_schedule(tmp_path):
    """The anchor keeps no state of its own: after a kill and a resume its step sizes go on from the step count,
    exactly as in the uninterrupted run."""
    import csv

    from test_run_matrix import StopAfterFirstCheckpoint

    def argv(out):
        return ["--env", "ButtonPress-v0", "--total-timesteps", "1024", "--n-envs", "2", "--seed", "1", "--out",
                str(out), "--eval-freq", "100000", "--n-eval-episodes", "1", "--checkpoint-freq", "256",
                "--verbose", "0", "--override", json.dumps(ANCHORED)]

    def rates(out):
        with open(out / "progress.csv") as fh:
            return [(int(float(r["time/total_timesteps"])), float(r["bc_anchor/learning_rate"]))
                    for r in csv.DictReader(fh) if r.get("bc_anchor/learning_rate")]

    whole, part = tmp_path / "whole", tmp_path / "part"
    train_ppo.main(argv(whole))
    with pytest.raises(KeyboardInterrupt):
        train_ppo.main(argv(part), callbacks=[StopAfterFirstCheckpoint(part)])
    train_ppo.main(argv(part))
    assert [s["start_step"] for s in json.loads((part / train_ppo.RUN_FILE).read_text())["sessions"]] == [258, 514]
    assert len(rates(whole)) == 6 and rates(part) == rates(whole)


# -- init_from: a second stage that goes on from a trained model (train_ppo.resolve_init_from) ----------------------
def _first_stage(tmp_path, env_id: str = "ButtonPress-v0") -> Path:
    out = tmp_path / "model_s4"
    train_ppo.main(["--env", env_id, "--total-timesteps", "256", "--n-envs", "2", "--seed", "3", "--out", str(out),
                    "--eval-freq", "100000", "--checkpoint-freq", "100000", "--verbose", "0",
                    "--override", json.dumps({**PPO_SMALL, "warm_start": None})])
    return out


def test_init_from_starts_from_the_models_weights_and_statistics(tmp_path):
    import hashlib
    import pickle

    import torch
    from stable_baselines3 import PPO

    first = _first_stage(tmp_path)
    second = tmp_path / "stage2"
    # learning rate 0: the update leaves the loaded weights as they are, so they must equal the first stage's
    train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "128", "--n-envs", "2", "--seed", "4",
                    "--stiffness", "300", "1200", "--out", str(second), "--eval-freq", "100000",
                    "--checkpoint-freq", "100000", "--verbose", "0", "--override",
                    json.dumps({**PPO_SMALL, "warm_start": None, "learning_rate": 0.0,
                                "init_from": str(tmp_path / "model_s{seed}")})])  # {seed}: this run's
    a = PPO.load(first / "final_model.zip", device="cpu").policy.state_dict()
    b = PPO.load(second / "final_model.zip", device="cpu").policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    fresh = PPO("MlpPolicy", gymnasium.make("ButtonPress-v0"), seed=4, device="cpu").policy.state_dict()
    assert not torch.equal(fresh["action_net.weight"], a["action_net.weight"])  # the check can fail
    with open(first / "vecnormalize.pkl", "rb") as fh:
        stats_a = pickle.load(fh)
    with open(second / "vecnormalize.pkl", "rb") as fh:
        stats_b = pickle.load(fh)
    # the statistics went on: 128 steps and the first reset of the 2 envs on top of the first stage's
    assert stats_b.obs_rms.count == pytest.approx(stats_a.obs_rms.count + 128 + 2)
    config = json.loads((second / "run_config.json").read_text())
    assert config["env_kwargs"]["stiffness"] == [300.0, 1200.0]
    assert config["init_from"]["steps"] == json.loads((first / "run.json").read_text())["num_timesteps"] == 256
    assert config["init_from"]["sha256"] == hashlib.sha256((first / "final_model.zip").read_bytes()).hexdigest()
    assert config["warm_start"] is None and not (second / warm_start.DEMOS_FILE).exists()


def test_init_from_is_checked_before_the_run_folder_is_written(tmp_path):
    first = _first_stage(tmp_path)
    cases = [({"init_from": str(tmp_path / "nothing")}, "no .*final_model.zip"),
             ({"init_from": str(first), "warm_start": {"episodes": 1}}, "exclude each other"),
             ({"init_from": 3}, "must be a folder")]
    for override, match in cases:
        out = tmp_path / "stage2"
        with pytest.raises(SystemExit, match=match):
            train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "128", "--n-envs", "2", "--out", str(out),
                            "--verbose", "0", "--override", json.dumps({**PPO_SMALL, "warm_start": None, **override})])
        assert not out.exists()
    out = tmp_path / "door"  # a button model cannot start a door run
    with pytest.raises(SystemExit, match="holds a ButtonPress-v0 / goal_delta model, not DoorOpen-v0"):
        train_ppo.main(["--env", "DoorOpen-v0", "--total-timesteps", "128", "--n-envs", "2", "--out", str(out),
                        "--verbose", "0", "--override", json.dumps({**PPO_SMALL, "warm_start": None,
                                                                    "init_from": str(first)})])
    assert not out.exists()
    (first / "vecnormalize.pkl").unlink()
    with pytest.raises(SystemExit, match="has no vecnormalize.pkl"):
        train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "128", "--n-envs", "2", "--out", str(out),
                        "--verbose", "0", "--override", json.dumps({**PPO_SMALL, "warm_start": None,
                                                                    "init_from": str(first)})])


# -- ButtonReleaseShaping (config key release_shaping) -----------------------------------------------------------
def test_release_shaping_is_potential_based_on_the_goals_depth_in_the_pressed_button():
    import wrappers

    gamma, weight, scale = 0.995, 2.0, 0.05
    env = wrappers.training_wrapper(None, None, None, {"weight": weight, "scale": scale}, gamma=gamma)(
        gymnasium.make("ButtonPress-v0", stiffness=400.0))
    assert isinstance(env, wrappers.ButtonReleaseShaping)
    plain = gymnasium.make("ButtonPress-v0", stiffness=400.0)

    def phi(unwrapped) -> float:  # from the world geometry: the goal's depth below the cap's rest top, once pressed
        task = unwrapped.task
        depth = float(np.dot(unwrapped.sim.goal_pos - task.button_top, task.button_axis))
        return -weight * min(1.0, max(0.0, depth) / scale) if task.max_travel >= 0.95 * task.travel else 0.0

    try:
        policy = make_policy("moving-goal", plain)
        (obs, info), _ = env.reset(seed=5), plain.reset(seed=5)
        previous, shaping, potentials = phi(env.unwrapped), [], []
        assert previous == 0.0  # not pressed at the start
        while True:
            action = policy(obs, info)
            obs, reward, term, trunc, info = env.step(action)
            _, plain_reward, *_ = plain.step(action)
            now = 0.0 if term else phi(env.unwrapped)
            assert info["reward_release_shaping"] == pytest.approx(gamma * now - previous, abs=1e-12)
            assert reward == pytest.approx(plain_reward + info["reward_release_shaping"], abs=1e-12)
            shaping.append(info["reward_release_shaping"])
            potentials.append(now)
            previous = now
            if term or trunc:
                break
        assert term and info["is_success"]  # the script presses and lets go: a terminal state, Phi = 0
        assert min(potentials) < -0.5  # after the latch the goal lies centimetres inside the button
        # the discounted shaping of the whole episode telescopes to gamma^T Phi(s_T) - Phi(s_0) = 0
        assert sum(gamma ** t * s for t, s in enumerate(shaping)) == pytest.approx(0.0, abs=1e-9)
    finally:
        env.close()
        plain.close()


def test_release_shaping_settings_and_task_are_checked(tmp_path):
    import wrappers

    for bad in ({"weight": 1.0}, {"weight": 1.0, "scale": 0.0}, {"weight": -1.0, "scale": 0.1},
                {"weight": True, "scale": 0.1}, {"weight": float("nan"), "scale": 0.1}):
        with pytest.raises(SystemExit, match="release_shaping"):
            wrappers.check_release_shaping(bad)
    with pytest.raises(ValueError, match="ButtonPress-v0 only"):
        wrappers.ButtonReleaseShaping(gymnasium.make("DoorOpen-v0"), 1.0, 0.05, 0.99)
    out = tmp_path / "door"
    with pytest.raises(SystemExit, match="ButtonPress-v0 only, not DoorOpen-v0"):
        train_ppo.main(["--env", "DoorOpen-v0", "--total-timesteps", "128", "--n-envs", "2", "--out", str(out),
                        "--verbose", "0", "--override", json.dumps({**PPO_SMALL, "warm_start": None,
                                                                    "release_shaping": {"weight": 1, "scale": 1}})])
    assert not out.exists()


# -- PressSpeedCost (config key press_speed_cost) ----------------------------------------------------------------
def test_press_speed_cost_charges_the_hands_speed_into_the_moving_cap_before_the_latch():
    """Against the plain env stepped with the same actions: the cost is the bounded form of the hand's speed along
    the press axis (from the world state: the hand's linear velocity and the button axis), charged only on steps
    with the cap at 70 % of its travel or more and not yet latched; the script (at most 0.018 m/s there, on its
    softest and longest training button) costs nothing with threshold 0.018, a press with its goal increments
    2.5 times the script's before the latch does, and the reward is the plain reward minus the cost, step for
    step."""
    import wrappers

    threshold, scale, weight = 0.018, 0.01, 2.0
    for (k, travel, boost), charged in (((100.0, 0.01, 1.0), False), ((200.0, 0.005, 1.0), False),
                                        ((200.0, 0.005, 2.5), True)):
        env = wrappers.training_wrapper(None, None, None, None, press_speed_cost={
            "threshold": threshold, "scale": scale, "weight": weight})(
            gymnasium.make("ButtonPress-v0", stiffness=k, travel=travel))
        plain = gymnasium.make("ButtonPress-v0", stiffness=k, travel=travel)
        try:
            policy = make_policy("moving-goal", plain)
            (obs, info), (raw, raw_info) = env.reset(seed=3), plain.reset(seed=3)
            costs, in_press = [], 0
            while True:
                action = np.array(policy(raw, raw_info), dtype=float)
                if not raw_info["pressed"]:
                    action[:3] *= boost
                obs, reward, term, trunc, info = env.step(action)
                raw, raw_reward, raw_term, raw_trunc, raw_info = plain.step(action)
                task = plain.unwrapped.task
                pressing = task.button_travel >= 0.7 * travel and not raw_info["pressed"]
                sim = plain.unwrapped.sim
                twist = np.empty(6)  # (angular, linear) of the hand site, world frame, from MuJoCo
                mujoco.mj_objectVelocity(sim.model, sim.data, mujoco.mjtObj.mjOBJ_SITE, sim.arm.ee_site, twist, 0)
                speed = float(twist[3:] @ task.button_axis) if pressing else 0.0
                expected = weight * min(1.0, max(0.0, speed - threshold) / scale)
                assert info["reward_press_speed"] == pytest.approx(expected, abs=1e-12)
                assert reward == pytest.approx(raw_reward - expected, abs=1e-12)
                in_press += pressing
                costs.append(expected)
                if term or trunc:
                    break
            assert in_press > 0 and raw_info["pressed"]  # the comparison covered the press
            assert (max(costs) > 0.0) == charged
        finally:
            env.close()
            plain.close()
    with pytest.raises(ValueError, match="ButtonPress-v0 only"):
        wrappers.PressSpeedCost(gymnasium.make("KnobTurn-v0"), 0.015, 0.01, 1.0)


# -- StallClockObservation (config key stall_clock): the policy's observation memory ------------------------------
def test_the_stall_clock_counts_the_consecutive_observations_with_the_hand_still():
    """Against a count kept here from the hand speeds of a scripted door episode (still below 1 cm/s): the appended
    value is min(n, horizon) / horizon, the rest of the observation is the plain env's, and a reset starts it at
    the reset observation again."""
    import wrappers

    from impedance_gym.observations import OBS

    speed, horizon = 0.01, 10
    env = wrappers.memory_wrapper({"speed": speed, "horizon": horizon})(gymnasium.make("DoorOpen-v0", stiffness=20.0))
    plain = gymnasium.make("DoorOpen-v0", stiffness=20.0)
    assert isinstance(env, wrappers.StallClockObservation)
    assert env.observation_space.shape == (plain.observation_space.shape[0] + 1,)
    assert env.observation_space.low[-1] == 0.0 and env.observation_space.high[-1] == 1.0
    try:
        script = make_policy("moving-goal", plain)
        # the script, then the goal left alone (zero increments: the hand comes to rest), then the script again:
        # each episode's count starts at its reset
        for seed, rest in ((3, False), (4, True), (5, False)):
            (obs, info), (raw, _) = env.reset(seed=seed), plain.reset(seed=seed)
            n, values = 0, []
            for _ in range(300):
                still = float(np.linalg.norm(raw[OBS["hand_linvel"]])) < speed
                n = n + 1 if still else 0
                assert np.array_equal(obs[:-1], raw) and obs[-1] == min(n, horizon) / horizon
                values.append(float(obs[-1]))
                action = np.zeros(plain.action_space.shape) if rest else script(raw, info)
                obs, _, term, trunc, info = env.step(action)
                raw, *_ = plain.step(action)
                if term or trunc:
                    break
            if rest:  # at rest the clock runs up to 1 and stays there
                assert values[-50:] == [1.0] * 50
            else:  # the script moves the hand with stops of a few steps (its stall check waits 6)
                assert 0.0 in values and 0.5 <= max(values) < 1.0 and len(set(values)) >= 6
    finally:
        env.close()
        plain.close()
    for bad in ({"speed": 0.01}, {"speed": 0.0, "horizon": 10}, {"speed": 0.01, "horizon": 2.5},
                {"speed": 0.01, "horizon": 0}, {"speed": float("nan"), "horizon": 10}):
        with pytest.raises(SystemExit, match="stall_clock"):
            wrappers.check_stall_clock(bad)


def test_a_stall_clock_run_trains_and_evaluates_on_the_plain_env_with_the_same_clock(tmp_path, monkeypatch):
    """train_ppo records the clock, its network reads 55 inputs on the door, and evaluate_policy gives the plain
    registered env's observations to the model through the same clock, reset at every episode: the model's
    inputs equal the training wrapper's observations of the same episode."""
    import wrappers

    clock = {"speed": 0.01, "horizon": 10}
    out = tmp_path / "run"
    final = train_ppo.main(["--env", "DoorOpen-v0", "--total-timesteps", "128", "--n-envs", "2", "--out", str(out),
                            "--eval-freq", "100000", "--checkpoint-freq", "100000", "--verbose", "0", "--override",
                            json.dumps({**PPO_SMALL, "warm_start": {"episodes": 1, "epochs": 1},
                                        "stall_clock": clock})])
    assert json.loads((out / "run_config.json").read_text())["stall_clock"] == clock
    demos = np.load(out / warm_start.DEMOS_FILE)
    assert demos["obs"].shape[1] == 55 and set(np.unique(demos["obs"][:, -1])) > {0.0, 1.0}  # the demos' clock too
    from stable_baselines3 import PPO

    model = PPO.load(final, device="cpu")
    assert model.observation_space.shape == (55,)
    seen = []
    real_predict = type(model).predict

    def recording_predict(self, obs, **kwargs):
        seen.append(np.array(obs))
        return real_predict(self, obs, **kwargs)

    monkeypatch.setattr(type(model), "predict", recording_predict)
    made = []
    real_make = gymnasium.make
    monkeypatch.setattr(gymnasium, "make", lambda env_id, **kw: made.append(kw) or real_make(env_id, **kw))
    evaluate_policy.main(["--model", str(final), "--stiffness-values", "10", "--episodes", "2", "--seed", "7",
                          "--policies", ""])
    assert made == [{"action_mode": "goal_delta", "stiffness": 10.0}]  # the plain env
    normalize = evaluate_policy.observation_normalizer(str(final))
    env = wrappers.StallClockObservation(real_make("DoorOpen-v0", stiffness=10.0), **clock)
    expected = []
    for seed in (7, 8):  # the two episodes again, the clock in the env wrapper as in training
        obs, _ = env.reset(seed=seed)
        while True:
            expected.append(normalize(obs))
            obs, _, term, trunc, _ = env.step(real_predict(model, normalize(obs), deterministic=True)[0])
            if term or trunc:
                break
    env.close()
    assert len(seen) == len(expected) and all(np.array_equal(a, b) for a, b in zip(seen, expected, strict=True))
    with pytest.raises(SystemExit, match="trained with stall_clock"):  # a second stage keeps the network's inputs
        (tmp_path / "model_s0").mkdir()
        for name in ("final_model.zip", "vecnormalize.pkl", "run_config.json", "run.json"):
            (tmp_path / "model_s0" / name).write_bytes((out / name).read_bytes())
        train_ppo.main(["--env", "DoorOpen-v0", "--total-timesteps", "128", "--n-envs", "2", "--out",
                        str(tmp_path / "stage2"), "--verbose", "0", "--override",
                        json.dumps({**PPO_SMALL, "warm_start": None, "init_from": str(tmp_path / "model_s{seed}")})])
    assert not (tmp_path / "stage2").exists()


# -- WrenchGain (config key wrench_gain): a training-time augmentation of the wrench PPO's envs show ---------------
def test_wrench_gain_scales_only_the_observed_wrench_by_one_log_uniform_gain_per_episode():
    """Against the plain env stepped with the same actions: the wrapper's observation is the plain one with the
    wrench rows times the episode's gain, reward and info are the plain env's (the costs read the true wrench), the
    gain is constant within an episode, log-uniform in [low, high] over many resets, and a seed gives the same gains
    without touching the env's own start states."""
    import wrappers

    from impedance_gym.observations import OBS

    wrench = OBS["wrench"]
    env = wrappers.WrenchGain(gymnasium.make("ButtonPress-v0", stiffness=400.0), 0.5, 2.0)
    plain = gymnasium.make("ButtonPress-v0", stiffness=400.0)
    try:
        script = make_policy("moving-goal", plain)
        pressed = False
        for seed in (3, 4):
            (obs, info), (raw, raw_info) = env.reset(seed=seed), plain.reset(seed=seed)
            script.reset()
            gain = env.gain
            assert 0.5 <= gain <= 2.0
            while True:
                assert env.gain == gain
                assert np.array_equal(np.delete(obs, np.r_[wrench]), np.delete(raw, np.r_[wrench]))
                assert np.array_equal(obs[wrench], raw[wrench] * gain)
                pressed = pressed or bool(np.any(raw[wrench][:3] != 0.0))
                action = script(raw, raw_info)  # the script reads the plain observation
                obs, reward, term, trunc, info = env.step(action)
                raw, raw_reward, raw_term, raw_trunc, raw_info = plain.step(action)
                assert (reward, term, trunc) == (raw_reward, raw_term, raw_trunc)
                assert info.keys() == raw_info.keys()
                if term or trunc:
                    break
        assert pressed  # the comparison covered contact (a non-zero wrench)
        gains = []
        env.reset(seed=11)
        for _ in range(4000):
            env.reset()
            gains.append(env.gain)
        logs = np.log(gains) / np.log(2.0)  # uniform on [-1, 1] for [0.5, 2]
        assert logs.min() >= -1.0 and logs.max() <= 1.0
        for q in (-0.5, 0.0, 0.5):  # the empirical CDF of U(-1, 1) within 3 standard errors (~0.024)
            assert abs(np.mean(logs < q) - (q + 1) / 2) < 0.024
        again = wrappers.WrenchGain(gymnasium.make("ButtonPress-v0", stiffness=400.0), 0.5, 2.0)
        again.reset(seed=11)
        same = []
        for _ in range(4000):
            again.reset()
            same.append(again.gain)
        again.close()
        assert same == gains
    finally:
        env.close()
        plain.close()
    for bad in ({"low": 0.5}, {"low": 0.0, "high": 2.0}, {"low": 2.0, "high": 0.5}, {"low": 0.5, "high": float("inf")},
                {"low": True, "high": 2.0}):
        with pytest.raises(SystemExit, match="wrench_gain"):
            wrappers.check_wrench_gain(bad)


def test_wrench_gain_after_press_scales_the_wrench_only_once_the_button_has_latched():
    """after_press: against the plain env stepped with the script's actions, the wrench (with goal=True the goal
    offset too) is shown as measured up to the latch and times the episode's gain on every observation from the
    step info["pressed"] turns true, the rest of the observation unchanged; an env
    without "pressed" in its info is refused; check_wrench_gain takes the flag as a boolean only."""
    import wrappers

    from impedance_gym.observations import OBS

    for goal in (False, True):  # goal: the goal offset is scaled with the wrench
        scaled = np.r_[OBS["wrench"], OBS["goal_rel_pos"]] if goal else np.r_[OBS["wrench"]]
        env = wrappers.WrenchGain(gymnasium.make("ButtonPress-v0", stiffness=400.0), 1.5, 2.0, after_press=True,
                                  goal=goal)
        plain = gymnasium.make("ButtonPress-v0", stiffness=400.0)
        try:
            script = make_policy("moving-goal", plain)
            (obs, info), (raw, raw_info) = env.reset(seed=5), plain.reset(seed=5)
            script.reset()
            before = after = 0
            while True:
                assert np.array_equal(np.delete(obs, scaled), np.delete(raw, scaled))
                contact = bool(np.any(raw[OBS["wrench"]][:3] != 0.0))
                if raw_info["pressed"]:
                    assert np.array_equal(obs[scaled], raw[scaled] * env.gain)
                    after += contact
                else:
                    assert np.array_equal(obs[scaled], raw[scaled])
                    before += contact
                action = script(raw, raw_info)
                obs, reward, term, trunc, info = env.step(action)
                raw, raw_reward, raw_term, raw_trunc, raw_info = plain.step(action)
                assert (reward, term, trunc) == (raw_reward, raw_term, raw_trunc)
                if term or trunc:
                    break
            assert raw_info["is_success"] and before > 0 and after > 0  # contact on both sides of the latch
        finally:
            env.close()
            plain.close()
    knob = wrappers.WrenchGain(gymnasium.make("KnobTurn-v0"), 1.0, 2.0, after_press=True)
    with pytest.raises(ValueError, match="pressed"):
        knob.reset(seed=0)
    knob.close()
    assert wrappers.check_wrench_gain({"low": 1.0, "high": 2.0, "after_press": True})["after_press"] is True
    assert wrappers.check_wrench_gain({"low": 1.0, "high": 2.0})["after_press"] is False
    assert wrappers.check_wrench_gain({"low": 1.0, "high": 2.0, "goal": True})["goal"] is True
    with pytest.raises(SystemExit, match="after_press"):
        wrappers.check_wrench_gain({"low": 1.0, "high": 2.0, "after_press": 1})


def test_a_wrench_gain_run_wraps_ppos_envs_only(tmp_path, monkeypatch):
    """train_ppo records the augmentation and wraps each of PPO's envs in it, but not the warm start's demonstration
    envs (the script acts on the wrench) nor the training evaluation env."""
    import wrappers

    made = []
    real_init = wrappers.WrenchGain.__init__

    def counting_init(self, env, low, high, after_press=False, goal=False):
        made.append(env.unwrapped)
        real_init(self, env, low, high, after_press, goal)

    monkeypatch.setattr(wrappers.WrenchGain, "__init__", counting_init)
    gain = {"low": 0.5, "high": 2.0}
    out = tmp_path / "run"
    train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "640", "--n-envs", "2", "--out", str(out),
                    "--eval-freq", "100000", "--checkpoint-freq", "100000", "--verbose", "0", "--override",
                    json.dumps({**PPO_SMALL, "warm_start": {"episodes": 1, "epochs": 1}, "wrench_gain": gain})])
    assert json.loads((out / "run_config.json").read_text())["wrench_gain"] == gain
    assert len(made) == 2  # one per PPO env: no demonstration or evaluation env
    demos = np.load(out / warm_start.DEMOS_FILE)
    assert len(demos["obs"]) > 50  # the demonstration ran (a successful episode), unwrapped
    with pytest.raises(SystemExit, match="wrench_gain"):
        train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "128", "--n-envs", "2", "--out",
                        str(tmp_path / "bad"), "--verbose", "0", "--override",
                        json.dumps({**PPO_SMALL, "warm_start": None, "wrench_gain": {"low": 2.0, "high": 1.0}})])
    assert not (tmp_path / "bad").exists()
    made.clear()  # with demonstrations: the warm start's envs (one per training travel) show the scaled wrench too
    out = tmp_path / "demos"
    train_ppo.main(["--env", "ButtonPress-v0", "--total-timesteps", "640", "--n-envs", "2", "--out", str(out),
                    "--eval-freq", "100000", "--checkpoint-freq", "100000", "--verbose", "0", "--override",
                    json.dumps({**PPO_SMALL, "warm_start": {"episodes": 1, "epochs": 1},
                                "wrench_gain": {**gain, "demonstrations": True}})])
    travels = len(json.loads((out / "run_config.json").read_text())["rank_env_kwargs"])
    assert len(made) == 2 + travels
    with pytest.raises(SystemExit, match="demonstrations"):
        wrappers.check_wrench_gain({**gain, "demonstrations": 1})


def test_a_demonstration_through_the_wrench_gain_shows_the_network_the_scaled_wrench_and_the_script_the_plain():
    """warm_start.rollout in a WrenchGain env against the same episode in the plain env: the script's actions (its
    labels, noise 0) are the same step for step (it reads ``plain_obs``), the recorded observations are the plain
    ones with the wrench times the episode's gain."""
    import wrappers

    from impedance_gym.observations import OBS

    wrench = OBS["wrench"]
    plain = gymnasium.make("ButtonPress-v0", stiffness=300.0)
    scaled = wrappers.WrenchGain(gymnasium.make("ButtonPress-v0", stiffness=300.0), 1.5, 2.0)
    try:
        a = warm_start.rollout(plain, make_policy("moving-goal", plain), seed=21)
        b = warm_start.rollout(scaled, make_policy("moving-goal", scaled), seed=21)
        gain = scaled.gain
        assert a["success"] and b["success"] and 1.5 <= gain <= 2.0
        assert np.array_equal(a["actions"], b["actions"]) and np.array_equal(a["rewards"], b["rewards"])
        assert np.array_equal(np.delete(a["obs"], np.r_[wrench], axis=1), np.delete(b["obs"], np.r_[wrench], axis=1))
        assert np.array_equal(b["obs"][:, wrench], a["obs"][:, wrench] * gain)
        assert np.abs(a["obs"][:, wrench][:, :3]).max() > 1.0  # the press loads the hand: the scaling is seen
    finally:
        plain.close()
        scaled.close()


# -- the warm start's teachers (baselines/teachers.py) -------------------------------------------------------------


def _labelled(env, policy, seed):
    """(observation, action, phase after acting) of every step of one episode, ``policy`` acting."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    steps = []
    while True:
        action = policy(obs, info)
        steps.append((obs, action, policy.phase))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return steps, info


@pytest.mark.parametrize("stiffness, travel", [(100.0, 0.005), (800.0, 0.01), (1600.0, 0.005)])
def test_the_latch_teacher_is_the_script_until_the_latch_and_retracts_on_it(stiffness, travel):
    """Before the latch the two teachers act alike step for step; the thesis's script goes on pressing after it on
    some steps (its retract waits for the sensed end of travel), the latch teacher retracts on the first latched
    observation and on every one after it; both succeed, the latch teacher pressing no harder."""
    env = gymnasium.make("ButtonPress-v0", stiffness=stiffness, travel=travel)
    try:
        script, script_info = _labelled(env, make_policy("moving-goal", env), 5)
        latch, latch_info = _labelled(env, teachers.make_teacher("moving-goal-latch", env), 5)
        first = next(i for i, (obs, _, _) in enumerate(latch) if obs[BUTTON_OBS["pressed"]] > 0.5)
        for (o1, a1, _), (o2, a2, _) in zip(script[:first], latch[:first], strict=True):
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(a1, a2)
        assert all(phase == 3 for _, _, phase in latch[first:])
        assert any(phase == 2 for obs, _, phase in script if obs[BUTTON_OBS["pressed"]] > 0.5)
        assert script_info["is_success"] and latch_info["is_success"]
        force = OBS["wrench"].start, OBS["wrench"].start + 3
        peak = [max(float(np.linalg.norm(o[force[0]:force[1]])) for o, _, _ in run) for run in (script, latch)]
        assert peak[1] <= peak[0] + 1e-9  # it stops pressing sooner, so it presses no harder
    finally:
        env.close()


def test_make_teacher_knows_the_package_scripts_and_refuses_what_it_does_not_know():
    button, knob = gymnasium.make("ButtonPress-v0"), gymnasium.make("KnobTurn-v0")
    try:
        assert type(teachers.make_teacher("moving-goal", button)).__name__ == "MovingGoalPolicy"
        assert teachers.make_teacher("moving-goal-latch", button).phase == 0
        with pytest.raises(ValueError, match="ButtonPress-v0 only"):
            teachers.make_teacher("moving-goal-latch", knob)
        with pytest.raises(ValueError, match="moving-goal-latch"):
            teachers.make_teacher("no-such-teacher", button)
    finally:
        button.close()
        knob.close()


def test_the_warm_start_labels_with_the_configured_teacher(tmp_path):
    """With ``policy: moving-goal-latch`` every labelled step equals that teacher's action on the observation."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    kwargs = {"stiffness": 400.0}
    venv = make_vec_env("ButtonPress-v0", n_envs=1, env_kwargs=kwargs)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu", seed=0)
    warm_start.warm_start(model, venv, "ButtonPress-v0", kwargs,
                          {"policy": "moving-goal-latch", "episodes": 1, "epochs": 1, "noise": 0.0}, seed=0,
                          out=tmp_path)
    data = np.load(tmp_path / warm_start.DEMOS_FILE)
    env = gymnasium.make("ButtonPress-v0", **kwargs)
    try:
        steps, _ = _labelled(env, teachers.make_teacher("moving-goal-latch", env), warm_start.DEMO_SEED_BASE)
    finally:
        env.close()
        venv.close()
    np.testing.assert_array_equal(data["obs"], np.array([o for o, _, _ in steps]))
    np.testing.assert_array_equal(data["actions"], np.clip(np.array([a for _, a, _ in steps]), -1.0, 1.0))
    assert np.any(data["obs"][:, BUTTON_OBS["pressed"]] > 0.5)


@pytest.mark.parametrize("stiffness, travel", [(100.0, 0.01), (1600.0, 0.005)])
def test_the_markov_teacher_presses_on_what_it_observes(stiffness, travel):
    """``moving-goal-markov``: every press action is a function of the observation (and the robot's torque ratio):
    a copy in the press phase whose script counters (lambda, slow steps, rest advance) hold nonsense acts alike
    step for step. It presses and releases the button, no harder than the thesis's script, its goal's lead past
    the hand growing as far as the button's static balance asks."""
    env = gymnasium.make("ButtonPress-v0", stiffness=stiffness, travel=travel)
    try:
        teacher = teachers.make_teacher("moving-goal-markov", env)
        obs, info = env.reset(seed=7)
        teacher.reset()
        pressing, leads = 0, []
        while True:
            before = teacher.phase
            action = teacher(obs, info)
            if before == 2 and teacher.phase == 2:
                copy = teachers.make_teacher("moving-goal-markov", env)
                copy.phase, copy.rot, copy.pre_press = 2, teacher.rot, teacher.pre_press
                copy.lam, copy.slow_steps, copy.rest_advance = 1.0, 99, -1.0
                np.testing.assert_array_equal(copy.act(obs, info), action)
                pressing += 1
                ob = ButtonObservation(obs)
                hand = float((ob.hand_pos - ob.button_top) @ ob.axis)
                leads.append(float((ob.goal_pos - ob.button_top) @ ob.axis) - hand)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert pressing > 20 and info["is_success"]
        # the static balance K_P * lead = k * depth: a stiff button needs a lead far past the first 5 mm
        need = stiffness * 0.9 * travel / 150.0  # K_P = 150 N/m (the env's default translational stiffness)
        assert max(leads) >= min(need, 0.02) and (stiffness < 1000 or max(leads) >= need)
        script, _ = _labelled(env, make_policy("moving-goal", env), 7)
        markov, _ = _labelled(env, teachers.make_teacher("moving-goal-markov", env), 7)
        force = slice(OBS["wrench"].start, OBS["wrench"].start + 3)
        peak = [max(np.linalg.norm(o[force]) for o, _, _ in run) for run in (script, markov)]
        assert peak[1] <= peak[0]
    finally:
        env.close()


@pytest.mark.parametrize("stiffness, travel", [(100.0, 0.01), (1600.0, 0.005)])
def test_the_observed_teacher_labels_a_driven_episode_from_each_observation_alone(stiffness, travel):
    """``moving-goal-observed`` has no episode state: on an episode another policy drives (the thesis's script, as
    a DAgger round's network would), a fresh copy acts exactly as the running teacher at every step, and its phase
    is "retract" exactly when the latch reads 1; on its own episodes it presses and lets go, no harder than the
    script."""
    env = gymnasium.make("ButtonPress-v0", stiffness=stiffness, travel=travel)
    try:
        observed, driver = teachers.make_teacher("moving-goal-observed", env), make_policy("moving-goal", env)
        obs, info = env.reset(seed=11)
        latched_steps = 0
        while True:
            label = observed(obs, info)
            np.testing.assert_array_equal(teachers.make_teacher("moving-goal-observed", env)(obs, info), label)
            latched = obs[BUTTON_OBS["pressed"]] > 0.5
            latched_steps += latched
            assert (observed.phase == 3) == latched
            obs, _, terminated, truncated, info = env.step(driver(obs, info))
            if terminated or truncated:
                break
        assert latched_steps > 0
        own, own_info = _labelled(env, teachers.make_teacher("moving-goal-observed", env), 7)
        script, _ = _labelled(env, make_policy("moving-goal", env), 7)
        assert own_info["is_success"]
        force = slice(OBS["wrench"].start, OBS["wrench"].start + 3)
        peak = [max(np.linalg.norm(o[force]) for o, _, _ in run) for run in (script, own)]
        assert peak[1] <= peak[0]
    finally:
        env.close()


def test_the_observed_teacher_backs_off_at_a_limit_and_presses_again_below_it():
    """At the torque limit the label moves the goal to a lead ``lambda_step`` shorter than the observed one, for that
    step only (the script gives up for the episode); on the same observation below the limit the lead is kept (the
    hand is moving; never below ``lambda_start``) and the press goes on."""
    env = gymnasium.make("ButtonPress-v0", stiffness=400.0)
    try:
        teacher = teachers.make_teacher("moving-goal-observed", env)
        obs, info = env.reset(seed=3)
        while True:  # drive the teacher into its press, some way into the travel, the hand moving
            action = teacher(obs, info)
            ob = ButtonObservation(obs)
            if (teacher.phase == 2 and obs[BUTTON_OBS["button_travel"]] > 0.001
                    and np.linalg.norm(ob.hand_vel) >= teacher.slow_speed):
                break
            obs, _, terminated, truncated, info = env.step(action)
            assert not (terminated or truncated)
        s = float((ob.hand_pos - ob.button_top) @ ob.axis)
        on_axis = ob.button_top + s * ob.axis
        lead = float((ob.goal_pos - on_axis) @ ob.axis)
        rot = ob.pressing_rotation()
        assert lead > teacher.lambda_step
        at_limit = teacher(obs, {**info, "max_torque_ratio": teacher.torque_ratio_limit})
        assert teacher.phase == 2
        want = teacher.action_towards(ob, on_axis + (lead - teacher.lambda_step) * ob.axis, rot)
        np.testing.assert_allclose(at_limit, want, rtol=0, atol=1e-12)
        below = teacher(obs, {**info, "max_torque_ratio": 0.0})
        kept = on_axis + max(teacher.lambda_start, lead) * ob.axis
        np.testing.assert_allclose(below, teacher.action_towards(ob, kept, rot), rtol=0, atol=1e-12)
        assert teacher.phase == 2 and not np.allclose(at_limit, below)
    finally:
        env.close()


def test_compare_teachers_counts_the_script_s_presses_after_the_latch(capsys):
    """``compare_teachers.py``: the thesis's script still presses on some latched steps, the latch teacher never."""
    import compare_teachers

    press, retract = compare_teachers.latched_labels("moving-goal", 100.0, 0.005, 1, 4000)
    assert press > 0 and retract > 0
    assert compare_teachers.latched_labels("moving-goal-latch", 100.0, 0.005, 1, 4000)[0] == 0
    # a driver that presses without settling 2 cm above the cap, as a network does: the stateful teachers stay in
    # their approach and label the press "go back up", the observed-phase teacher never before the latch
    env = gymnasium.make("ButtonPress-v0", stiffness=400.0, travel=0.0075)
    try:
        lead = teachers.make_teacher("moving-goal-observed", env)
        driven = {n: compare_teachers.driven_labels(n, lambda o: lead(o, None), 400.0, 0.0075, 1, 7000)
                  for n in ("moving-goal-observed", "moving-goal-markov")}
    finally:
        env.close()
    assert driven["moving-goal-observed"][0] == 0 < driven["moving-goal-observed"][1]
    assert driven["moving-goal-markov"][0] > 0.3 * driven["moving-goal-markov"][1]
    compare_teachers.main(["--values", "200", "--travels", "0.005", "--episodes", "1", "--ambiguity-episodes", "1"])
    out = capsys.readouterr().out
    assert "moving-goal-markov: 100%" in out and "200 N/m x 5 mm" in out
    with pytest.raises(SystemExit):
        compare_teachers.main(["--episodes", "0"])
