"""A behaviour-cloning warm start for PPO from a scripted policy (issue 9's demonstration lever).

Training-time only: the demonstrations come from the *training* env (the same kwargs PPO trains on: its
stiffness range, its reward; a config's ``warm_start.env_kwargs`` can widen them for the demonstrations alone,
e.g. stiffer doors than PPO trains on, so that the clone sees states PPO's range never reaches), labelled by a
scripted policy of the package (``moving-goal`` for the button, the grasping scripts for knob and door) or a
teacher of ``baselines/teachers.py`` (``moving-goal-latch``, ``moving-goal-markov``, ``moving-goal-observed``:
the button's script retracting on the latch, raising lambda on every still step, and reading its phase from every
observation, the one the button's configs use with DAgger), which
reads only the observation and the robot's own
``info["max_torque_ratio"]``, never a hidden property. Nothing here changes the env that
``evaluate_policy.py`` evaluates (the plain registered id).

Steps, run once by ``train_ppo.py`` before a fresh run's first PPO update when its config has ``warm_start``:

1. ``episodes`` demonstration episodes, the script acting (seeds ``DEMO_SEED_BASE + 10_000 * seed + i``, apart
   from the training envs' seeds and from every evaluation seed);
2. ``dagger_rounds`` rounds of DAgger (Ross et al. 2011): ``dagger_episodes`` episodes each, the current
   network acting (its mean action) while the script, run in the shadow on the same observations, labels
   every step; all labelled steps are kept;
3. after each round, supervised training of the PPO policy on every labelled step so far: the mean action
   regresses onto the script's action (MSE), the value head onto the discounted return of the demonstration
   episodes (normalised rewards, as VecNormalize will give PPO);
4. VecNormalize's observation statistics start from the demonstration observations and its return
   statistics from the demonstration rewards, so the normalisation PPO starts with is the one the network
   was fitted under.

Every demonstration and DAgger env step counts towards the run's budget: ``model.num_timesteps`` starts at
their number, so "1 M env steps" includes them. ``warm_start.json`` in the run folder records the steps, the
losses and the script's and the network's success per round.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

DEMO_SEED_BASE = 3_000_000  # demonstration episode seeds: far from the training (seed + rank) and eval seeds
DEFAULTS: dict[str, Any] = {
    "policy": "moving-goal",  # the scripted policy (or teachers.TEACHERS entry) that labels
    "episodes": 40,  # script-driven episodes
    "noise": 0.1,  # std of Gaussian noise added to the script's action while it drives (DART); labels stay clean
    "dagger_rounds": 0,  # learner-driven rounds (off: on the button they made the fit worse, baselines/README.md)
    "dagger_episodes": 20,  # learner-driven, script-labelled episodes per round
    "epochs": 50,  # passes over the labelled data after each round
    "batch_size": 256,
    "learning_rate": 1e-3,
    "value_coef": 0.5,
    "env_kwargs": {},  # extra env kwargs of the demonstration and DAgger envs only, on top of the training ones
}
KEYS = frozenset(DEFAULTS)
DEMOS_FILE = "demonstrations.npz"  # in the run folder: every labelled step of the warm start
ANCHOR_DEFAULTS: dict[str, Any] = {
    "learning_rate": 1e-4,  # Adam step size of the anchor's first rollout
    "decay": 0.99,  # per PPO rollout: the step size of rollout k is learning_rate * decay ** k
    "steps": 20,  # Adam steps per rollout (a fresh optimiser each): as many as one PPO update of the configs
    "batch_size": 256,
}


def settings(config: dict[str, Any] | bool) -> dict[str, Any]:
    """The warm-start settings: ``DEFAULTS`` updated by ``config`` (True: the defaults); unknown keys refused."""
    given = {} if config is True else dict(config)
    unknown = set(given) - KEYS
    if unknown:
        raise SystemExit(f"warm_start: unknown keys {sorted(unknown)}; known: {sorted(KEYS)}")
    out = {**DEFAULTS, **given}
    if not isinstance(out["noise"], (int, float)) or isinstance(out["noise"], bool) or not 0 <= out["noise"] <= 1:
        raise SystemExit(f"warm_start: noise must be a number in [0, 1], got {out['noise']!r}")
    for key in ("episodes", "dagger_rounds", "dagger_episodes", "epochs", "batch_size"):
        if not isinstance(out[key], int) or isinstance(out[key], bool) or out[key] < 0:
            raise SystemExit(f"warm_start: {key} must be an integer >= 0, got {out[key]!r}")
    if out["episodes"] < 1 or out["batch_size"] < 1:
        raise SystemExit("warm_start: episodes and batch_size must be >= 1")
    if not isinstance(out["env_kwargs"], dict) or not all(isinstance(k, str) for k in out["env_kwargs"]):
        raise SystemExit(f"warm_start: env_kwargs must be an object of env kwargs, got {out['env_kwargs']!r}")
    return out


def _teacher_observation(env, obs: np.ndarray) -> np.ndarray:
    """What the script reads: the env's own observation where a training wrapper shows the network another one
    (``wrappers.WrenchGain.plain_obs``), else ``obs``."""
    try:
        plain = env.get_wrapper_attr("plain_obs")
    except AttributeError:
        return obs
    return obs if plain is None else plain


def rollout(env, expert, seed: int, learner=None, noise: float = 0.0, rng=None) -> dict[str, Any]:
    """One episode; the expert labels every step, ``learner(obs) -> action`` acts if given (else the expert,
    plus Gaussian noise of std ``noise`` drawn from ``rng``, clipped to [-1, 1]).

    Returns the observations, the expert's actions, the rewards and whether the episode succeeded."""
    obs, info = env.reset(seed=seed)
    expert.reset()
    observations, labels, rewards = [], [], []
    success = False
    while True:
        label = np.clip(np.asarray(expert(_teacher_observation(env, obs), info), dtype=np.float64), -1.0, 1.0)
        observations.append(np.asarray(obs, dtype=np.float64))
        labels.append(label)
        if learner is not None:
            action = learner(obs)
        elif noise > 0.0:
            action = np.clip(label + rng.normal(0.0, noise, size=label.shape), -1.0, 1.0)
        else:
            action = label
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        success = success or bool(info.get("is_success", False))
        if terminated or truncated:
            break
    return {"obs": np.array(observations), "actions": np.array(labels), "rewards": np.array(rewards),
            "success": success}


def discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    out = np.zeros_like(rewards)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + gamma * acc
        out[t] = acc
    return out


def init_normalization(venv, episodes: list[dict[str, Any]], gamma: float) -> None:
    """Start ``venv``'s (a VecNormalize) observation and return statistics from the demonstration episodes,
    updated the way VecNormalize updates them (the return: the running discounted sum of each episode)."""
    venv.obs_rms.update(np.concatenate([e["obs"] for e in episodes]))
    for e in episodes:
        running = 0.0
        partial = []
        for r in e["rewards"]:
            running = running * gamma + r
            partial.append(running)
        venv.ret_rms.update(np.array(partial))


def fit(model, episodes: list[dict[str, Any]], normalize, reward_scale: float, gamma: float,
        cfg: dict[str, Any], rng: np.random.Generator, value: bool) -> dict[str, float]:  # fmt: skip
    """Supervised training of ``model.policy``: mean action -> the labels, value -> the demonstration returns."""
    import torch

    policy = model.policy
    obs = np.concatenate([normalize(e["obs"]) for e in episodes]).astype(np.float32)
    act = np.concatenate([e["actions"] for e in episodes]).astype(np.float32)
    # value targets only where the script acted (a DAgger episode's return is the learner's, not the script's)
    ret = np.concatenate([discounted(np.clip(e["rewards"] / reward_scale, -10, 10), gamma) if e["expert"]
                          else np.full(len(e["rewards"]), np.nan) for e in episodes]).astype(np.float32)
    optimiser = torch.optim.Adam(policy.parameters(), lr=cfg["learning_rate"])
    n = len(obs)
    obs_t, act_t, ret_t = torch.as_tensor(obs), torch.as_tensor(act), torch.as_tensor(ret)
    last = {"bc_loss": float("nan"), "value_loss": float("nan")}
    policy.set_training_mode(True)
    for _ in range(cfg["epochs"]):
        order = rng.permutation(n)
        totals, values, batches = 0.0, 0.0, 0
        for start in range(0, n, cfg["batch_size"]):
            idx = torch.as_tensor(order[start:start + cfg["batch_size"]])
            features = policy.extract_features(obs_t[idx], policy.pi_features_extractor)
            latent_pi, latent_vf = policy.mlp_extractor(features)
            mean = policy.action_net(latent_pi)
            loss = torch.mean((mean - act_t[idx]) ** 2)
            vloss = torch.zeros(())
            target = ret_t[idx]
            known = ~torch.isnan(target)
            if value and bool(known.any()):
                v = policy.value_net(latent_vf).squeeze(-1)
                vloss = torch.mean((v[known] - target[known]) ** 2)
            optimiser.zero_grad()
            (loss + cfg["value_coef"] * vloss).backward()
            optimiser.step()
            totals += float(loss.detach())
            values += float(vloss.detach())
            batches += 1
        last = {"bc_loss": totals / batches, "value_loss": values / batches}
    policy.set_training_mode(False)
    return last


def warm_start(model, venv, env_id: str, env_kwargs: dict[str, Any], config: dict[str, Any] | bool, seed: int,
               out: str | Path, gamma: float = 0.99, rank_kwargs: list[dict] | None = None,
               wrap=None) -> int:  # fmt: skip
    """Fit ``model`` (a fresh SB3 PPO) to the scripted policy; returns the env steps used.

    ``venv``: the training VecEnv (a VecNormalize whose statistics are initialised here, or a plain VecEnv).
    ``rank_kwargs``: the training envs' own extra kwargs (``rank_env_kwargs``); episode i is run in an env with
    ``rank_kwargs[i % len]``, so the demonstrations cover what PPO trains on, and the warm start's own
    ``env_kwargs`` on top (demonstration and DAgger envs only; PPO's envs never get them). ``wrap``: the training envs'
    reward wrappers (``baselines/wrappers.py``), applied to the demonstration envs too (their rewards train the
    value head)."""
    import gymnasium
    import torch
    from stable_baselines3.common.vec_env import VecNormalize
    from teachers import make_teacher

    import impedance_gym  # noqa: F401

    cfg = settings(config)
    started = time.perf_counter()
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    variants = [{**env_kwargs, **extra, **cfg["env_kwargs"]} for extra in (rank_kwargs or [{}])]
    envs = [gymnasium.make(env_id.split(":")[-1], **kw) for kw in variants]
    if wrap is not None:
        envs = [wrap(e) for e in envs]
    experts = [make_teacher(cfg["policy"], e) for e in envs]
    norm = venv if isinstance(venv, VecNormalize) else None
    next_seed = DEMO_SEED_BASE + 10_000 * int(seed)
    record: dict[str, Any] = {"settings": cfg, "rounds": []}
    episodes: list[dict[str, Any]] = []
    try:
        for i in range(cfg["episodes"]):
            env, expert = envs[i % len(envs)], experts[i % len(envs)]
            episodes.append({**rollout(env, expert, next_seed, noise=float(cfg["noise"]), rng=rng), "expert": True})
            next_seed += 1
        if norm is not None:
            init_normalization(norm, episodes, gamma)

        def normalize(o):
            return norm.normalize_obs(o) if norm is not None and norm.norm_obs else o

        reward_scale = float(np.sqrt(norm.ret_rms.var + norm.epsilon)) if norm is not None and norm.norm_reward else 1.0
        losses = fit(model, episodes, normalize, reward_scale, gamma, cfg, rng, value=True)
        record["rounds"].append({"round": 0, "driver": cfg["policy"], "episodes": cfg["episodes"],
                                 "steps": int(sum(len(e["rewards"]) for e in episodes)),
                                 "success": float(np.mean([e["success"] for e in episodes])), **losses})

        def learner(o):
            return model.predict(normalize(o), deterministic=True)[0]

        for r in range(1, cfg["dagger_rounds"] + 1):
            batch = []
            for i in range(cfg["dagger_episodes"]):
                env, expert = envs[i % len(envs)], experts[i % len(envs)]
                batch.append({**rollout(env, expert, next_seed, learner=learner), "expert": False})
                next_seed += 1
            episodes.extend(batch)
            losses = fit(model, episodes, normalize, reward_scale, gamma, cfg, rng, value=True)
            record["rounds"].append({"round": r, "driver": "network", "episodes": len(batch),
                                     "steps": int(sum(len(e["rewards"]) for e in batch)),
                                     "success": float(np.mean([e["success"] for e in batch])), **losses})
    finally:
        for env in envs:
            env.close()
    steps = int(sum(len(e["rewards"]) for e in episodes))
    record.update(steps=steps, labelled_steps=steps, wall_s=time.perf_counter() - started,
                  seeds=[DEMO_SEED_BASE + 10_000 * int(seed), next_seed - 1])
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / "warm_start.json").write_text(json.dumps(record, indent=2) + "\n")
    # the script-labelled steps (raw observations), for a later BC anchor (BCAnchor) and a resumed run
    np.savez_compressed(Path(out) / DEMOS_FILE, obs=np.concatenate([e["obs"] for e in episodes]),
                        actions=np.concatenate([e["actions"] for e in episodes]))
    for row in record["rounds"]:
        print(f"warm start round {row['round']} ({row['driver']} acting, {row['episodes']} episodes, "
              f"{row['steps']} steps): success {row['success']:.0%}, bc loss {row['bc_loss']:.4g}, "
              f"value loss {row['value_loss']:.4g}", flush=True)
    return steps


def anchor_settings(config: dict[str, Any] | bool) -> dict[str, Any]:
    """The BC anchor's settings: ``ANCHOR_DEFAULTS`` updated by ``config`` (True: the defaults); unknown keys and
    out-of-range values refused."""
    given = {} if config is True else dict(config)
    unknown = set(given) - set(ANCHOR_DEFAULTS)
    if unknown:
        raise SystemExit(f"bc_anchor: unknown keys {sorted(unknown)}; known: {sorted(ANCHOR_DEFAULTS)}")
    out = {**ANCHOR_DEFAULTS, **given}
    checks = {"learning_rate": lambda v: 0 < v <= 1e-2, "decay": lambda v: 0 < v <= 1,
              "steps": lambda v: isinstance(v, int) and v >= 1, "batch_size": lambda v: isinstance(v, int) and v >= 1}
    for key, ok in checks.items():
        value = out[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not ok(value):
            raise SystemExit(f"bc_anchor: bad {key} {value!r}")
    return out


def anchor_callback(run_dir: str | Path, config: dict[str, Any] | bool, seed: int, rollout_steps: int):
    """A stable-baselines3 callback that keeps PPO fine-tuning near the warm start's demonstrations (a BC anchor,
    after DAPG, Rajeswaran et al. 2018, with interleaved instead of summed losses).

    Before every PPO update (``on_rollout_end``), ``steps`` Adam steps of the behaviour-cloning loss of the warm
    start (the policy's mean action against the script's label, MSE) on minibatches of the run's own
    ``demonstrations.npz``, normalised with the training VecNormalize's current statistics, at a step size
    ``learning_rate * decay ** k`` for the k-th rollout since the warm start. Training-time only: the evaluated
    env and model format are unchanged. Resume-exact: k comes from the step count, the minibatches from
    ``(seed, k)`` and the optimiser is fresh each rollout, so the callback carries no state of its own."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = anchor_settings(config)
    run_dir = Path(run_dir)
    demos = run_dir / DEMOS_FILE
    record = run_dir / "warm_start.json"
    if not demos.is_file() or not record.is_file():
        raise SystemExit(f"bc_anchor needs the warm start's {DEMOS_FILE} and warm_start.json in {run_dir}")
    first_step = int(json.loads(record.read_text())["steps"])

    class BCAnchor(BaseCallback):
        def _on_training_start(self) -> None:
            data = np.load(demos)
            self.demo_obs, self.demo_act = data["obs"], torch.as_tensor(data["actions"], dtype=torch.float32)

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            policy, env = self.model.policy, self.model.get_env()
            k = max(0, (int(self.model.num_timesteps) - first_step) // rollout_steps - 1)
            lr = cfg["learning_rate"] * cfg["decay"] ** k
            obs = env.normalize_obs(self.demo_obs) if isinstance(env, VecNormalize) and env.norm_obs else self.demo_obs
            obs_t = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
            rng = np.random.default_rng([int(seed), k])
            params = [*policy.pi_features_extractor.parameters(), *policy.mlp_extractor.policy_net.parameters(),
                      *policy.action_net.parameters()]
            optimiser = torch.optim.Adam(params, lr=lr)
            policy.set_training_mode(True)
            for _ in range(cfg["steps"]):
                idx = torch.as_tensor(rng.integers(0, len(obs_t), size=cfg["batch_size"]))
                features = policy.extract_features(obs_t[idx], policy.pi_features_extractor)
                mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
                loss = torch.mean((mean - self.demo_act[idx]) ** 2)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
            policy.set_training_mode(False)
            self.logger.record("bc_anchor/loss", float(loss.detach()))
            self.logger.record("bc_anchor/learning_rate", lr)

    return BCAnchor()
