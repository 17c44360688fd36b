"""Training-time reward wrappers for the PPO baselines (never part of the evaluation env).

``ContactForceCost``: a per-step cost on the contact force the hand exerts, for tasks whose own
``force_penalty`` charges nothing (they state no needed force: KnobTurn-v0, DoorOpen-v0) or whose margin (2 N
above the need) is coarser than the scripted policy's forces (the knob's script grasps and turns with 0.4 N).
``reward -= weight * min(1, max(0, F - threshold) / scale)`` with F the step's peak contact force (every
physics step, the env's ``sim.step_peak_force``), in ``info["reward_contact_force"]``. A config enables it with
``"force_cost": {"threshold": N, "scale": N, "weight": w}``; ``train_ppo.py`` wraps the training envs and the
warm start's demonstration envs, and ``evaluate_policy.py`` never does.

``TorqueRatioCost``: the same bounded form on the step's max joint torque ratio (|tau| / peak torque, every physics
step, ``sim.step_torque_ratio``), ``reward -= weight * min(1, max(0, ratio - threshold) / scale)``, in
``info["reward_torque_ratio"]``; config key ``"torque_cost"``. The env's own ``torque_penalty`` starts charging at
ratio 1; this one can start below it, for tasks whose scripted policy runs well below the peaks (the door's turns
at 0.85, so issue 9's bound of 1.2x the script's is 1.02).

``ActionChangeCost``: the same bounded form on how much the goal part of the action (its first six elements: the
goal's translation and rotation increments, or targets in ``goal_absolute``) changes from one step to the next, the
largest element of ``|a_t - a_(t-1)|`` (the action before an episode's first is 0: the goal at rest), in
``info["reward_action_change"]``; config key ``"action_cost"``. An abrupt reversal of the goal loads the arm for a
step: the button's learned release right after the ``pressed`` latch (z from -0.05 to +0.55 in one step) is a
one-step torque spike that a per-step torque cost charges at most once. No config uses it: piloted on the button,
it made the policies keep pushing after the latch (baselines/README.md, *Issue 9's targets*).

``PressSpeedCost`` (ButtonPress-v0 only): the same bounded form on the hand's speed into the button (m/s, the
observation's ``hand_linvel`` along the press axis) on the steps the cap has moved 70 % of its travel or more and
the ``pressed`` latch has not yet come, in ``info["reward_press_speed"]``; config key ``"press_speed_cost"``. What
it is for: the button's learned presses reach the end of the travel at up to 0.024 m/s where the scripted moving
goal is at most at 0.013 (200 N/m; 0.018 on its softest, longest training button, 100 N/m x 10 mm), and the
cap's end stop then decelerates the hand in one step, joint S1's torque spike at the latch (1.21-1.26 of the peaks
at 200 N/m for the seventh wrench-gain pilot's seed 2; halving the press action over the last 1.5 mm takes it to
1.08-1.13 and the spike stays whatever the action after the latch is; baselines/README.md). No config uses it.

``ButtonReleaseShaping`` (ButtonPress-v0 only): potential-based shaping (Ng, Harada and Russell 1999) towards
taking the goal back out of the button once it has been pressed, ``Phi(s) = -weight * pressed * min(1, max(0,
depth) / scale)`` with ``depth = (x_d - cap top at rest) . press axis`` (m: how far the goal lies inside the
button) and ``pressed`` the env's latch; ``reward += gamma * Phi(s') - Phi(s)`` with gamma PPO's and ``Phi = 0`` at a
terminal state, so a whole episode's shaping telescopes to ``gamma^T Phi(s_T) - Phi(s_0)`` and the optimal policy
is that of the plain reward. In ``info["reward_release_shaping"]``; config key ``"release_shaping": {"weight": w,
"scale": m}``. What it is for: a policy that gates its release on the contact force stops retracting on a
button stiffer than any in training (its goal still centimetres inside, the button held at 40 % travel); this
makes the goal's depth itself pay, a signal that does not scale with the stiffness. No config uses it: with the
steeper torque cost it was the button's recipe for one test, 7 of 10 seeds against 8 (baselines/README.md, *Issue 9's
targets*).

``StallClockObservation`` (config key ``"stall_clock": {"speed": m/s, "horizon": steps}``): not a reward term but
a memory for the policy, the one part of the scripted moving goal's state that an observation does not show. The
scripts raise their temporary goal's lead once the hand has been slower than 1 cm/s for 6 steps (integral action);
a policy that sees one observation cannot tell a hand that has just stopped from one stalled for a second, so it
learns one lead per door angle or button depth and stops there on a door or button stiffer than any in training.
The wrapper appends ``c = min(n, horizon) / horizon`` to the observation, ``n`` the number of consecutive
observations (the reset's included) with the hand's speed (``OBS["hand_linvel"]``) below ``speed``. It reads
nothing but the observation, so it is the policy's own preprocessing: ``train_ppo.py`` wraps the training, warm
start and training-evaluation envs with it, records it in ``run_config.json``, and ``evaluate_policy.py`` runs the
plain registered env with the same clock (:class:`StallClock`) in front of the model, reset at every episode.

``WrenchGain`` (config key ``"wrench_gain": {"low": g0, "high": g1}``): not a reward term but a training-time
augmentation of what the policy feels. Each episode draws one gain ``g`` log-uniformly from ``[low, high]`` and
multiplies the observation's measured wrench (``OBS["wrench"]``) by it; the physics, the reward, ``info`` and every
safety cost use the true wrench. What it is for: a policy that gates its release on the force it feels meets, on a
button twice as stiff as any in training, force and depth pairs it never saw (at 1.9 mm of travel a 1600 N/m button
pushes back with 3 N, an 800 N/m one with 1.5 N); with ``g`` up to 2 those readings occur in training while the
dynamics stay those of the training stiffness range. PPO's envs get it; the warm start's demonstrations only with
``"demonstrations": true``, and then the script acts on the plain observation (``plain_obs``: a privileged teacher)
while the network is fitted to the scaled one it will see in PPO; the training evaluations and ``evaluate_policy.py``
run the plain env, so a model trained with it is evaluated exactly as every other. Its generator is seeded by the first
reset's seed (0 without one), so a run stays deterministic. ``"after_press": true`` scales only the observations
after the button has latched (``info["pressed"]``): the release phase, where a 1600 N/m button's readings lie outside
training, while the press is shown its force as measured (a gain during the press taught seed 8 to stop short);
``"goal": true`` scales the goal's offset from the hand by the same gain (force over K_P in the static balance), so
that wrench and offset together read as a button ``g`` times as stiff at the same travel.
No config uses it: of nine pilots on the button's seeds 2 and 8 (and 4), one (with ``PressSpeedCost``) passed both
on development seeds and then 7 of 10 seeds on the held-out test (baselines/README.md, *Issue 9's targets*).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from impedance_gym.observations import OBS

KEYS = ("threshold", "scale", "weight")


def _check_settings(config: Any, name: str, keys: tuple[str, ...]) -> dict[str, float]:
    """A wrapper's settings object with exactly ``keys``, each a finite number >= 0 and ``scale`` > 0, as floats."""
    if not isinstance(config, dict) or set(config) != set(keys):
        raise SystemExit(f"{name} must be an object with the keys {keys}, got {config!r}")
    for key in keys:
        value = config[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0 \
                or (key == "scale" and value <= 0):
            raise SystemExit(f"{name}.{key} must be a finite number >= 0 (scale > 0), got {value!r}")
    return {key: float(config[key]) for key in keys}


def check_force_cost(config: dict[str, Any], name: str = "force_cost") -> dict[str, float]:
    """The wrapper's settings from a config's ``force_cost`` (or ``torque_cost``, ``action_cost``) object, checked."""
    return _check_settings(config, name, KEYS)


def _require_button(env: gymnasium.Env, what: str) -> None:
    """ValueError unless ``env`` is ButtonPress-v0 (a wrapper that reads the button's latch, travel and axis)."""
    from impedance_gym.tasks.button import ButtonPressTask

    if not isinstance(getattr(env.unwrapped, "task", None), ButtonPressTask):
        raise ValueError(f"{what} is for ButtonPress-v0 only (it reads the button's latch and axis)")


class _BoundedCost(gymnasium.Wrapper):
    """Subtract ``weight * min(1, max(0, x - threshold) / scale)`` from the reward, x the step's ``QUANTITY`` of the
    env's simulation (``value``), and report the cost in ``info[INFO_KEY]``."""

    QUANTITY = ""
    INFO_KEY = ""

    def __init__(self, env: gymnasium.Env, threshold: float, scale: float, weight: float) -> None:
        super().__init__(env)
        self.threshold, self.scale, self.weight = float(threshold), float(scale), float(weight)

    def value(self, action, obs, info) -> float:
        """The step's quantity, from the action taken, the observation after it and its info."""
        return float(getattr(self.env.unwrapped.sim, self.QUANTITY))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        value = self.value(action, obs, info)
        cost = self.weight * min(1.0, max(0.0, value - self.threshold) / self.scale)
        info[self.INFO_KEY] = cost
        return obs, float(reward) - cost, terminated, truncated, info


class ContactForceCost(_BoundedCost):
    """A bounded cost on the step's peak contact force (see the module docstring)."""

    QUANTITY = "step_peak_force"
    INFO_KEY = "reward_contact_force"


class TorqueRatioCost(_BoundedCost):
    """A bounded cost on the step's max joint torque ratio (see the module docstring)."""

    QUANTITY = "step_torque_ratio"
    INFO_KEY = "reward_torque_ratio"


class PressSpeedCost(_BoundedCost):
    """A bounded cost on the hand's speed into the button over the last part of the travel, before the latch
    (ButtonPress-v0 only; see the module docstring)."""

    INFO_KEY = "reward_press_speed"
    NEAR_END = 0.7  # charged once the cap has moved this fraction of its full travel

    def __init__(self, env: gymnasium.Env, threshold: float, scale: float, weight: float) -> None:
        _require_button(env, "press_speed_cost")
        super().__init__(env, threshold, scale, weight)

    def value(self, action, obs, info) -> float:
        task = self.env.unwrapped.task
        if task.button_travel < self.NEAR_END * task.travel or info["pressed"]:
            return 0.0
        return float(np.asarray(obs)[OBS["hand_linvel"]] @ task.button_axis)


class ActionChangeCost(_BoundedCost):
    """A bounded cost on the step-to-step change of the action's goal part (see the module docstring)."""

    INFO_KEY = "reward_action_change"
    GOAL_PART = 6

    def __init__(self, env: gymnasium.Env, threshold: float, scale: float, weight: float) -> None:
        super().__init__(env, threshold, scale, weight)
        self._previous = np.zeros(self.GOAL_PART)

    def reset(self, **kwargs):
        self._previous = np.zeros(self.GOAL_PART)
        return self.env.reset(**kwargs)

    def value(self, action, obs, info) -> float:
        goal = np.clip(np.asarray(action, dtype=float)[: self.GOAL_PART], -1.0, 1.0)
        change = float(np.max(np.abs(goal - self._previous)))
        self._previous = goal
        return change


SHAPING_KEYS = ("weight", "scale")


def check_release_shaping(config: dict[str, Any]) -> dict[str, float]:
    """``release_shaping``'s settings, checked: weight >= 0, scale > 0 (m)."""
    return _check_settings(config, "release_shaping", SHAPING_KEYS)


class ButtonReleaseShaping(gymnasium.Wrapper):
    """Potential-based shaping towards a goal out of the pressed button (see the module docstring)."""

    INFO_KEY = "reward_release_shaping"

    def __init__(self, env: gymnasium.Env, weight: float, scale: float, gamma: float) -> None:
        super().__init__(env)
        _require_button(env, "release_shaping")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
        self.weight, self.scale, self.gamma = float(weight), float(scale), float(gamma)
        self._phi = 0.0

    def potential(self) -> float:
        env = self.env.unwrapped
        task = env.task
        if not task.pressed:
            return 0.0
        depth = float((np.asarray(env.sim.goal_pos) - task.button_top) @ task.button_axis)
        return -self.weight * min(1.0, max(0.0, depth) / self.scale)

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self._phi = self.potential()
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated else self.potential()
        shaping = self.gamma * phi - self._phi
        self._phi = phi
        info[self.INFO_KEY] = shaping
        return obs, float(reward) + shaping, terminated, truncated, info


STALL_KEYS = ("speed", "horizon")


def check_stall_clock(config: dict[str, Any]) -> dict[str, float]:
    """``stall_clock``'s settings, checked: speed > 0 (m/s), horizon a whole number of steps >= 1."""
    settings = _check_settings(config, "stall_clock", STALL_KEYS)
    if settings["speed"] <= 0 or settings["horizon"] < 1 or settings["horizon"] != int(settings["horizon"]):
        raise SystemExit(f"stall_clock needs speed > 0 and a whole horizon >= 1, got {config!r}")
    return settings


class StallClock:
    """How long the hand has been still, from the observations alone: call it on every observation of an episode
    (the reset's first) and it returns the observation with ``min(n, horizon) / horizon`` appended, ``n`` the
    number of consecutive observations with the hand slower than ``speed``; ``reset()`` before each episode."""

    def __init__(self, speed: float, horizon: float) -> None:
        self.speed, self.horizon = float(speed), int(horizon)
        self.n = 0

    def reset(self) -> None:
        self.n = 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        still = float(np.linalg.norm(obs[OBS["hand_linvel"]])) < self.speed
        self.n = self.n + 1 if still else 0
        return np.append(obs, min(self.n, self.horizon) / self.horizon).astype(obs.dtype)


class StallClockObservation(gymnasium.Wrapper):
    """The env's observation with the stall clock appended (see the module docstring); reward and info unchanged."""

    def __init__(self, env: gymnasium.Env, speed: float, horizon: float) -> None:
        super().__init__(env)
        self.clock = StallClock(speed, horizon)
        box = env.observation_space
        self.observation_space = gymnasium.spaces.Box(np.append(box.low, 0.0).astype(box.dtype),
                                                      np.append(box.high, 1.0).astype(box.dtype), dtype=box.dtype)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.clock.reset()
        return self.clock(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self.clock(obs), reward, terminated, truncated, info


GAIN_KEYS = ("low", "high")
GAIN_FLAGS = ("demonstrations", "after_press", "goal")  # optional booleans of wrench_gain, false by default


def check_wrench_gain(config: dict[str, Any]) -> dict[str, Any]:
    """``wrench_gain``'s settings, checked: 0 < low <= high, both finite, and the optional ``demonstrations``
    (true/false, default false: whether the warm start's demonstrations show the scaled wrench too) and
    ``after_press`` (true/false, default false: scale only once the button has latched, ``info["pressed"]``) and
    ``goal`` (true/false, default false: scale the goal's position relative to the hand, ``OBS["goal_rel_pos"]``, by
    the same gain)."""
    if not isinstance(config, dict):
        raise SystemExit(f"wrench_gain must be an object with the keys {GAIN_KEYS} (and {GAIN_FLAGS}), "
                         f"got {config!r}")
    flags = {}
    for key in GAIN_FLAGS:
        flags[key] = config.get(key, False)
        if not isinstance(flags[key], bool):
            raise SystemExit(f"wrench_gain.{key} must be true or false, got {flags[key]!r}")
    settings = _check_settings({k: v for k, v in config.items() if k not in GAIN_FLAGS}, "wrench_gain", GAIN_KEYS)
    if not 0.0 < settings["low"] <= settings["high"]:
        raise SystemExit(f"wrench_gain needs 0 < low <= high, got {config!r}")
    return {**settings, **flags}


class WrenchGain(gymnasium.Wrapper):
    """The observation's wrench times one gain per episode, log-uniform in [low, high] (see the module docstring);
    reward, info and the env's physics unchanged. ``gain``: the current episode's. ``after_press``: only on the
    observations after the button has latched (``info["pressed"]``, ButtonPress-v0), the release phase; before it
    the wrench is shown as measured. ``goal``: the goal's position relative to the hand is scaled with the wrench
    (in the impedance law's static balance the offset is the force over K_P, so both together read as a button
    ``gain`` times as stiff at the same travel)."""

    def __init__(self, env: gymnasium.Env, low: float, high: float, after_press: bool = False,
                 goal: bool = False) -> None:
        super().__init__(env)
        if not 0.0 < low <= high or not np.isfinite(high):
            raise ValueError(f"wrench_gain needs 0 < low <= high, got {low!r}, {high!r}")
        self.low, self.high, self.after_press, self.goal = float(low), float(high), bool(after_press), bool(goal)
        self._rng: np.random.Generator | None = None
        self.gain = 1.0
        self.plain_obs: np.ndarray | None = None

    def _observe(self, obs: np.ndarray, info: dict) -> np.ndarray:
        """Keep the env's observation as ``plain_obs`` (a privileged teacher reads it, ``warm_start.rollout``) and
        return a copy with the wrench (and under ``goal`` the goal offset) scaled (under ``after_press`` only once
        ``info["pressed"]``)."""
        self.plain_obs = np.asarray(obs)
        obs = np.array(obs, copy=True)
        if self.after_press:
            if "pressed" not in info:
                raise ValueError("wrench_gain after_press needs an env whose info has 'pressed' (ButtonPress-v0)")
            if not info["pressed"]:
                return obs
        obs[OBS["wrench"]] *= self.gain
        if self.goal:
            obs[OBS["goal_rel_pos"]] *= self.gain
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None or self._rng is None:  # its own stream: the env's start states are not touched
            self._rng = np.random.default_rng([0 if seed is None else int(seed), 0x9A17])
        self.gain = float(np.exp(self._rng.uniform(np.log(self.low), np.log(self.high))))
        return self._observe(obs, info), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observe(obs, info), reward, terminated, truncated, info


def memory_wrapper(stall_clock: dict[str, float] | None):
    """The policy's observation memory as an env wrapper (identity when none is set), for every env whose
    observations reach the network in training: PPO's, the warm start's and the training evaluations'."""

    def wrap(env: gymnasium.Env) -> gymnasium.Env:
        return StallClockObservation(env, **stall_clock) if stall_clock else env

    return wrap


def training_wrapper(force_cost: dict[str, float] | None, torque_cost: dict[str, float] | None,
                     action_cost: dict[str, float] | None = None,
                     release_shaping: dict[str, float] | None = None, gamma: float = 0.99,
                     stall_clock: dict[str, float] | None = None,
                     wrench_gain: dict[str, Any] | None = None,
                     press_speed_cost: dict[str, float] | None = None):  # fmt: skip
    """One function that wraps a training env in the configured cost and shaping wrappers, the wrench gain
    (PPO's envs only, see the module docstring) and, outermost, the policy's observation memory (identity when none
    is set); ``gamma``: the discount the shaping uses (PPO's)."""
    memory = memory_wrapper(stall_clock)

    def wrap(env: gymnasium.Env) -> gymnasium.Env:
        if force_cost:
            env = ContactForceCost(env, **force_cost)
        if torque_cost:
            env = TorqueRatioCost(env, **torque_cost)
        if action_cost:
            env = ActionChangeCost(env, **action_cost)
        if release_shaping:
            env = ButtonReleaseShaping(env, gamma=gamma, **release_shaping)
        if press_speed_cost:
            env = PressSpeedCost(env, **press_speed_cost)
        if wrench_gain:
            env = WrenchGain(env, wrench_gain["low"], wrench_gain["high"], wrench_gain.get("after_press", False),
                             wrench_gain.get("goal", False))
        return memory(env)

    return wrap
