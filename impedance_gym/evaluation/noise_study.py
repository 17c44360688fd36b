"""The F/T- and joint-noise studies of the report: the noise-to-torque gain and how noisy episodes fail.

Noise-to-torque gain. The law (:mod:`impedance_gym.controller`) takes the measured wrench h_e twice::

    u = B y + C + G - tau_passive + J^T h_e,    y = J_A^+ M_d^-1 (... - h_e) + (null space)

so a noise sample n added to h_e changes the commanded torque by ``du = G n`` with::

    G = J^T - B J^+ M_d^-1  (= J^T (I - Lambda M_d^-1) for a square J, Lambda = (J B^-1 J^T)^-1)

Baxter's task-space inertia Lambda (3-11 kg translational) is much larger than M_d = 1, so the second term
dominates and the gain grows as 1/M_d. For i.i.d. noise of std sigma on all six components a joint's torque
noise has std ``sigma * ||G_i||`` (the row norm): :func:`analytic_gain`. :func:`measured_gain` measures it in
closed loop: the arm at rest at its ready posture with x_d at the hand, noise injected, the applied torque's
std over the env steps (the last physics step of each) per N of noise. The closed loop adds the arm's motion
response on top of the direct feedthrough; with the noise held per 20 ms control step it is larger.

Failure modes (:func:`failure_mode`), from a sweep row (``results.parquet``): ``success``; ``unstable``;
``force limit`` (``force_limit_exceeded``); ``approach stall`` (never grasped, the script still in phase 1:
the hand never came to rest 6 cm in front of the knob); ``no grasp`` (phase 2: at the knob, the weld never
engaged); ``torque limit`` (grasped, and a commanded torque saturated or reached the moving goal's 0.95 hold
threshold); ``time limit`` (grasped, within the torque limits, not at the target held when the 10 s ran out).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

S1 = 1  # index of Baxter's shoulder pitch joint S1 (s0, s1, e0, e1, w0, w1, w2)
TORQUE_HOLD_RATIO = 0.95  # the moving-goal scripts hold once a commanded torque reaches this fraction of its peak
FAILURE_MODES = ("torque limit", "approach stall", "no grasp", "force limit", "time limit", "unstable")


def _env(md: float, **kwargs):
    import gymnasium as gym

    from impedance_gym.controller import ImpedanceGains

    env = gym.make("DoorOpen-v0", door_pos_range=(0.0, 0.0, 0.0), max_force=None, **kwargs)
    env.unwrapped.sim.base_gains = ImpedanceGains(md=np.full(6, float(md)))  # start_episode installs it
    return env


def gain_matrix(env) -> np.ndarray:
    """G (7, 6): d(commanded torque)/d(measured wrench) at the env's current state, from B and J (numpy)."""
    import mujoco

    u = env.unwrapped
    m, d, ctrl = u.sim.model, u.sim.data, u.sim.controller
    jac = np.zeros((6, m.nv))
    mujoco.mj_jacSite(m, d, jac[:3], jac[3:], u.sim.arm.ee_site)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)  # this MuJoCo: (model, data, out), as in the controller
    j = jac[:, :7]
    pinv = j.T @ np.linalg.inv(j @ j.T + ctrl.pinv_damping2 * np.eye(6))
    return j.T - mass[:7, :7] @ pinv @ np.diag(1.0 / ctrl.gains.md)


def analytic_gain(md: float, seed: int = 0) -> np.ndarray:
    """Per-joint torque noise std per N of i.i.d. wrench noise, ``||G_i||``, at the ready posture (N m per N)."""
    env = _env(md)
    try:
        env.reset(seed=seed)
        return np.linalg.norm(gain_matrix(env), axis=1)
    finally:
        env.close()


def measured_gain(md: float, sigma: float = 0.05, per: str = "physics_step", seconds: float = 2.0,
                  seed: int = 0) -> dict[str, Any]:  # fmt: skip
    """Closed-loop torque noise at rest (x_d at the hand, hand open, no contact), every physics step.

    After the reset (the arm at its ready posture) the simulation runs one physics step at a time for
    ``seconds`` with wrench noise of std ``sigma`` drawn as the env draws it (``per``: a fresh sample every
    physics step, or one per 20-step control step, held), the commanded torque recorded at each. Returns the
    per-joint std after the first 0.5 s, per N of noise (``"gain"``, (7,)), the same of the noise-free run
    (``"quiet"``: its residual drift, N m; ``"static"``: its mean torque, N m), the largest torque ratio and
    whether each run stayed stable (``"stable"``, ``"quiet_stable"``); ``"speed"``: the hand's RMS speed per N of
    noise (m/s per N, from its position at every physics step)."""
    out: dict[str, Any] = {}
    for key, noise in (("gain", sigma), ("quiet", 0.0)):
        env = _env(md)
        try:
            env.reset(seed=seed)
            sim = env.unwrapped.sim
            rng = np.random.default_rng(seed)
            n = int(round(seconds / sim.model.opt.timestep))
            skip = env.unwrapped.frame_skip
            samples = rng.normal(0.0, 1.0, size=(n, 6)) * noise
            if per == "control_step":
                samples = np.repeat(samples[::skip], skip, axis=0)[:n]
            taus, hand, ratio, stable = np.zeros((n, 7)), np.zeros((n, 3)), 0.0, True
            for i in range(n):
                if not sim.run(1, None, samples[i:i + 1]):
                    stable = False
                    taus, hand = taus[:i], hand[:i]
                    break
                taus[i] = sim.data.ctrl[sim.arm.actuator]
                hand[i] = sim.hand_pos
                ratio = max(ratio, sim.step_torque_ratio)
            first = int(round(0.5 / sim.model.opt.timestep))
            std = taus[first:].std(axis=0) if len(taus) > first + 10 else np.full(7, math.nan)
            speed = np.linalg.norm(np.diff(hand[first:], axis=0), axis=1) / sim.model.opt.timestep
            out[key] = std / noise if noise else std
            if noise:
                out["max_ratio"], out["stable"] = ratio, stable
                # hand speed RMS per N of noise: what the scripts' rest test (1 cm/s) sees
                out["speed"] = float(np.sqrt(np.mean(speed**2))) / noise if len(speed) else math.nan
            else:
                out["quiet_stable"] = stable
                out["static"] = taus[first:].mean(axis=0) if len(taus) > first + 10 else np.full(7, math.nan)
        finally:
            env.close()
    return out


def failure_mode(row: dict[str, Any] | Any) -> str:
    """The outcome of one sweep row (a dict or a pandas row): ``success`` or one of :data:`FAILURE_MODES`."""
    get = row.get
    if bool(get("is_success")):
        return "success"
    if bool(get("unstable")):
        return "unstable"
    if bool(get("force_limit_exceeded") or False):
        return "force limit"
    if not bool(get("grasped") or False):
        phase = get("policy_phase")
        return "approach stall" if phase is not None and not math.isnan(float(phase)) and phase <= 1 else "no grasp"
    if bool(get("torque_saturated")) or float(get("max_torque_ratio") or 0.0) >= TORQUE_HOLD_RATIO:
        return "torque limit"
    return "time limit"


def failure_table(results, param: str, unit: str) -> str:
    """Markdown: per value of ``param`` (and policy), episodes, successes (and how many of them saturated a
    torque on the way), and the count of each failure mode."""
    lines = [f"| {param} ({unit}) | policy | episodes | success | successes with a saturated torque | "
             + " | ".join(FAILURE_MODES) + " |", "|" + "---|" * (5 + len(FAILURE_MODES))]
    res = results[results["error"].isna()] if "error" in results.columns else results
    for (value, policy), group in res.groupby([param, "policy"], sort=False):
        modes = [failure_mode(r) for _, r in group.iterrows()]
        ok = group[[m == "success" for m in modes]]
        sat = int(ok["torque_saturated"].astype(bool).sum()) if len(ok) else 0
        counts = [str(modes.count(m)) for m in FAILURE_MODES]
        lines.append(f"| {value:g} | {policy} | {len(group)} | {modes.count('success')} | {sat} | "
                     + " | ".join(counts) + " |")
    return "\n".join(lines)
