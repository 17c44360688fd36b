"""Peer of Wipe-v0: robosuite's Wipe (Panda, OSC_POSE, 20 Hz): env steps/s and a force-in-band share.

robosuite 1.5.2 does not run with this project's MuJoCo 4 (an assertion in ``get_joint_qpos_addr``), so it
lives in its own virtual environment with MuJoCo 3.3.7 (``benchmarks/setup_robosuite_venv.sh``):

    sh benchmarks/setup_robosuite_venv.sh /tmp/rsvenv
    /tmp/rsvenv/bin/python benchmarks/robosuite_wipe.py [--seconds 10] [--seeds 5] [--seed 0]

``benchmarks/wipe_vs_robosuite.py --robosuite-python /tmp/rsvenv/bin/python`` runs it right after measuring
Wipe-v0, in the same invocation. It prints ONE JSON line on stdout (robosuite's own log goes to stderr):

* ``random``: env steps/s with uniform random actions in the action box for ``--seconds`` of wall time,
  resetting on ``done`` (the resets are inside the timing, as in ``step_speed.py``);
* ``policy``: a scripted force-holding policy ("press-and-sweep"), one episode per seed (``--seeds``
  episodes, seeds ``--seed``, ``--seed`` + 1, ...), ``--horizon`` env steps each (240 = 12 s at 20 Hz, the
  simulated length of a Wipe-v0 episode).

robosuite has no force band of its own (its score is the share of dirt markers wiped), so the force-in-band
share is defined as for Wipe-v0 (``impedance_gym/tasks/wipe.py``): per episode, the share of env steps from the
first contact on (contact force > 0.05 N) to the end of the episode with ``|F_n - target| <= tolerance``
(5 +- 1 N by default: pass Wipe-v0's ``--target``/``--tolerance``); also the env steps from the first
contact to the first step in the band and the share in the band from that step on. ``F_n`` is sampled once per env step,
after the step, in two ways:

* ``contact`` (the headline, like Wipe-v0's ``info["normal_force"]``, the true force): the world-z
  component of the contact forces between the wiping tool's geoms and the table, from ``mj_contactForce``;
* ``sensor`` (what a robosuite policy sees): the wrist force sensor (``robot.ee_force``) minus robosuite's
  own bias (``env.ee_force_bias``, the reading after the first step), rotated to world and taken along -z.

The policy (it reads only the observation, the wrist sensor and the known table direction, +z):
1. descend (``a_z = -0.4`` above 4 cm over the table top, then ``-0.06``) until the sensed force exceeds 1 N;
2. then integrate the sensed force error into the z action, ``a_z += 0.002 (F_n - target)`` per step (the
   OSC_POSE delta action is a goal offset from the current pose, so ``a_z`` sets the pushing force), while
   sweeping along y at ``a_y = 0.15`` between y = -0.25 and 0.25 m, holding x and the starting orientation.
It does not aim for the dirt markers: ``markers_wiped`` is reported for information only.

Env options: robosuite's Wipe defaults (its table height and friction are fixed; the wiping tool's contact is
MuJoCo's default soft contact on a rigid table), with no renderer and no camera observations. That includes
``hard_reset=True``, which rebuilds the model, the ``MjSim`` and the robot objects on every reset, the first one
included: a robot, sim or sensor reference taken before ``env.reset()`` is stale afterwards and its force
reading never changes (``env.robots[0]`` is a new object), so this script takes its references after each
reset. ``--soft-reset`` sets ``hard_reset=False`` (``sim.reset()`` only; cheaper resets).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import time

import mujoco
import numpy as np
import robosuite
import robosuite.utils.transform_utils as T
from robosuite.controllers import load_composite_controller_config

CONTACT_FORCE = 0.05  # N: first contact, as in Wipe-v0
TOUCH_FORCE = 1.0  # N: the policy's "touched" threshold on the sensed force (robosuite's contact_threshold)
GAIN = 0.002  # a_z per N of force error per env step
SWEEP_SPEED = 0.15  # a_y while in contact (x 0.05 m per unit: a 7.5 mm lead on the current position)
SWEEP_HALF = 0.25  # m: the sweep turns at |y| = 0.25
APPROACH_HEIGHT = 0.04  # m above the table top: fast descent above it, slow below


def mean_or_none(values: list) -> float | None:
    """Mean of the values that are not None (None if there are none)."""
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def make_env(horizon: int, control_freq: int, seed: int, hard_reset: bool = True):
    config = load_composite_controller_config(controller="BASIC")  # the Panda's arm: OSC_POSE, kp 150
    return robosuite.make("Wipe", robots="Panda", controller_configs=config, has_renderer=False,
                          has_offscreen_renderer=False, use_camera_obs=False, control_freq=control_freq,
                          horizon=horizon, hard_reset=hard_reset, seed=seed)  # fmt: skip


def reseed(env, seed: int) -> None:
    """Reseed the env's generator in place (the arena keeps a reference to the same Generator)."""
    env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state


class ForceReader:
    """The pad's normal force on the table (true contact force and wrist sensor), N, along -world z."""

    def __init__(self, env) -> None:
        self.env = env
        self.robot = env.robots[0]
        self.arm = self.robot.arms[0]
        gripper = self.robot.gripper[self.arm]
        self.m, self.d = env.sim.model._model, env.sim.data._data
        sensor = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_SENSOR, gripper.important_sensors["force_ee"])
        self.site = int(self.m.sensor_objid[sensor])
        self.pad = {mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in gripper.contact_geoms}
        self.table = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_GEOM, "table_collision")
        self._f6 = np.zeros(6)

    def contact(self) -> float:
        total = 0.0
        for i in range(self.d.ncon):
            con = self.d.contact[i]
            if self.table in (con.geom1, con.geom2) and (con.geom1 in self.pad or con.geom2 in self.pad):
                mujoco.mj_contactForce(self.m, self.d, i, self._f6)
                total += self._f6[0] * abs(con.frame[2])  # the normal force's world-z component
        return float(total)

    def sensor(self) -> float:
        f = self.robot.ee_force[self.arm] - self.env.ee_force_bias[self.arm]
        return -float((self.d.site_xmat[self.site].reshape(3, 3) @ f)[2])


def random_speed(env, seconds: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    low, high = env.action_spec
    reseed(env, seed)
    env.reset()
    for _ in range(10):  # warm up
        env.step(rng.uniform(low, high))
    reseed(env, seed)
    env.reset()
    steps = resets = 0
    reset_s = 0.0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, done, _ = env.step(rng.uniform(low, high))
        steps += 1
        if done:
            t_reset = time.perf_counter()
            env.reset()
            reset_s += time.perf_counter() - t_reset
            resets += 1
    wall = time.perf_counter() - t0
    return {"env_steps": steps, "wall_s": wall, "resets": resets, "reset_s": reset_s, "env_steps_per_s": steps / wall,
            "env_steps_per_s_without_resets": steps / (wall - reset_s),
            "sim_s_per_wall_s": steps * env.control_timestep / wall}  # fmt: skip


def press_and_sweep(env, seed: int, horizon: int, target: float, tolerance: float) -> dict:
    reseed(env, seed)
    obs = env.reset()
    forces = ForceReader(env)  # after the reset: a hard reset replaces the sim and the robot objects
    table_top = float(env.table_offset[2])
    x0 = obs["robot0_eef_pos"].copy()
    q0 = obs["robot0_eef_quat"].copy()
    touched, a_z, direction = False, -0.4, 1.0
    counted = in_band_contact = in_band_sensor = 0
    first_in_band: int | None = None  # counted steps before the first in-band one
    contact_forces: list[float] = []
    started = False
    t0 = time.perf_counter()
    steps = 0
    for _ in range(horizon):
        p, q = obs["robot0_eef_pos"], obs["robot0_eef_quat"]
        f_sensor = forces.sensor()
        action = np.zeros(6)
        action[0] = np.clip(-(p[0] - x0[0]) / 0.05, -0.3, 0.3)
        rotation_error = T.quat2axisangle(T.quat_multiply(q0, T.quat_inverse(q)))
        action[3:6] = np.clip(rotation_error, -1.0, 1.0)  # 0.5 rad per unit: half the error per step
        if not touched:
            if f_sensor > TOUCH_FORCE:
                touched, a_z = True, -0.03
            else:
                a_z = -0.4 if p[2] > table_top + APPROACH_HEIGHT else -0.06
        if touched:
            a_z = float(np.clip(a_z + GAIN * (f_sensor - target), -0.5, 0.2))
            if p[1] > SWEEP_HALF:
                direction = -1.0
            elif p[1] < -SWEEP_HALF:
                direction = 1.0
            action[1] = SWEEP_SPEED * direction
        action[2] = a_z
        obs, _, done, _ = env.step(action)
        steps += 1
        f_contact, f_sensor = forces.contact(), forces.sensor()
        started = started or f_contact > CONTACT_FORCE
        if started:
            counted += 1
            good = abs(f_contact - target) <= tolerance
            if good and first_in_band is None:
                first_in_band = counted - 1
            in_band_contact += good
            in_band_sensor += abs(f_sensor - target) <= tolerance
            contact_forces.append(f_contact)
        if done:
            break
    wall = time.perf_counter() - t0
    return {"seed": seed, "env_steps": steps, "steps_after_first_contact": counted,
            "force_in_band_share": in_band_contact / counted if counted else 0.0,
            "sensor_force_in_band_share": in_band_sensor / counted if counted else 0.0,
            "steps_to_band": first_in_band,
            "hold_share": in_band_contact / (counted - first_in_band) if first_in_band is not None else 0.0,
            "mean_force": float(np.mean(contact_forces)) if contact_forces else 0.0,
            "force_std": float(np.std(contact_forces)) if contact_forces else 0.0,
            "markers_wiped": len(env.wiped_markers), "markers": env.num_markers,
            "env_steps_per_s": steps / wall}  # fmt: skip


def summary(episodes: list[dict], horizon: int) -> dict:
    shares = [e["force_in_band_share"] for e in episodes]
    counted = sum(e["steps_after_first_contact"] for e in episodes)
    return {"name": "press-and-sweep", "horizon": horizon, "episodes": episodes,
            "force_in_band_share_mean": float(np.mean(shares)), "force_in_band_share_min": float(np.min(shares)),
            "force_in_band_share_max": float(np.max(shares)),
            "force_in_band_share_pooled": (sum(e["force_in_band_share"] * e["steps_after_first_contact"]
                                               for e in episodes) / counted) if counted else 0.0,
            "hold_share_mean": float(np.mean([e["hold_share"] for e in episodes])),
            "steps_to_band_mean": mean_or_none([e["steps_to_band"] for e in episodes]),
            "sensor_force_in_band_share_mean": float(np.mean([e["sensor_force_in_band_share"] for e in episodes])),
            "mean_force": float(np.mean([e["mean_force"] for e in episodes])),
            "markers_wiped_mean": float(np.mean([e["markers_wiped"] for e in episodes])),
            "env_steps_per_s": float(np.mean([e["env_steps_per_s"] for e in episodes]))}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds of random actions")
    parser.add_argument("--seeds", type=int, default=5, help="scripted-policy episodes (one per seed; 0: none)")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--horizon", type=int, default=240, help="env steps per scripted episode")
    parser.add_argument("--control-freq", type=int, default=20)
    parser.add_argument("--target", type=float, default=5.0, help="force band centre, N")
    parser.add_argument("--tolerance", type=float, default=1.0, help="force band half-width, N")
    parser.add_argument("--soft-reset", action="store_true", help="hard_reset=False (default: robosuite's True)")
    args = parser.parse_args()
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)

    load_before = os.getloadavg()
    t0 = time.perf_counter()
    env = make_env(args.horizon, args.control_freq, args.seed, not args.soft_reset)
    make_s = time.perf_counter() - t0
    random = random_speed(env, args.seconds, args.seed)
    episodes = [press_and_sweep(env, args.seed + i, args.horizon, args.target, args.tolerance)
                for i in range(args.seeds)]  # fmt: skip
    result = {
        "env": "robosuite Wipe", "robot": "Panda", "controller": "OSC_POSE (BASIC composite config)",
        "control_freq_hz": args.control_freq, "physics_dt_s": float(env.model_timestep),
        "physics_steps_per_env_step": int(round(env.control_timestep / env.model_timestep)),
        "robosuite": robosuite.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__,
        "python": platform.python_version(), "hard_reset": not args.soft_reset, "make_s": make_s,
        "load_before": load_before, "load_after": os.getloadavg(), "band": [args.target, args.tolerance],
        "random": random, "policy": summary(episodes, args.horizon) if episodes else None,
    }  # fmt: skip
    env.close()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
