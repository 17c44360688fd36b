"""The substep loop compiled: ``frame_skip`` physics steps of [measure -> impedance law -> saturate -> step].

Each Python-level call costs about 1 us, as much as a fifth of a raw ``mj_step`` of this model, so the
whole loop runs in one numba function. It calls MuJoCo's C API (``mj_step1``, ``mj_jacSite``,
``mj_jacDot``, ``mj_fullM``, ``mj_step2``, and for noisy joint sensing ``mj_kinematics`` ...
``mj_rne``) directly through ctypes on the raw ``MjModel``/``MjData`` pointers, and the same compiled
kernels as the controller and the F/T sensor (:func:`impedance_gym.controller._impedance_kernel`,
:func:`impedance_gym.sensing._wrench_kernel`). ``InteractionEnv`` uses it when the controller backend
is ``"numba"``; the Python loop in ``InteractionEnv._simulate_python`` is the reference it is tested
against (``tests/test_substeps.py``).

The compiled function embeds the addresses of this process's libmujoco functions, so it is compiled
once per process on first use (a few seconds) rather than cached on disk.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import mujoco
import numpy as np

from impedance_gym.controller import HAVE_NUMBA, _impedance_kernel, njit
from impedance_gym.sensing import _wrench_kernel

_LOOP = None


def _libmujoco() -> ctypes.CDLL:
    here = os.path.dirname(mujoco.__file__)
    patterns = ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")
    candidates = sorted(path for pattern in patterns for path in glob.glob(os.path.join(here, pattern)))
    if not candidates:
        raise ImportError(f"libmujoco not found next to {mujoco.__file__}")
    return ctypes.CDLL(candidates[0])


def _build():
    lib = _libmujoco()
    vp, ci = ctypes.c_void_p, ctypes.c_int

    def fn(name, *argtypes):
        f = getattr(lib, name)
        f.argtypes = list(argtypes)
        f.restype = None
        return f

    step1 = fn("mj_step1", vp, vp)
    step2 = fn("mj_step2", vp, vp)
    jac_site = fn("mj_jacSite", vp, vp, vp, vp, ci)
    jac_dot = fn("mj_jacDot", vp, vp, vp, vp, vp, ci)
    full_m = fn("mj_fullM", vp, vp, vp)
    kinematics = fn("mj_kinematics", vp, vp)
    com_pos = fn("mj_comPos", vp, vp)
    make_m = fn("mj_makeM", vp, vp)
    com_vel = fn("mj_comVel", vp, vp)
    passive = fn("mj_passive", vp, vp)
    rne = fn("mj_rne", vp, vp, ci, vp)

    @njit
    def loop(
        n, m_ptr, d_ptr, dm_ptr, noisy,
        d_qpos, d_qvel, dm_qpos, dm_qvel, arm_qadr, arm_dof, q_noise,
        src_ee_pos, src_ee_mat, src_qpos, src_qvel, src_bias, src_passive,
        jac, jacdot, mass, ee_site, ee_body,
        goal_pos, goal_mat, kp, kd, md, posture, k_post, d_null, damping2, tau_limit,
        ctrl, act, tau,
        s_force, s_torque, ft_mat, ft_pos, ee_pos, com, ximat, inertia_diag, origin, cvel, cacc, hand_mass,
        wrench, measured_wrench, ft_noise, use_ft_noise, track_qadr, track_max,
    ):  # fmt: skip
        step_ratio = 0.0
        saturated = False
        peak = 0.0
        nv = d_qvel.shape[0]
        for i in range(n):
            step1(m_ptr, d_ptr)
            if noisy:
                for k in range(d_qpos.shape[0]):
                    dm_qpos[k] = d_qpos[k]
                for k in range(nv):
                    dm_qvel[k] = d_qvel[k]
                for k in range(arm_qadr.shape[0]):
                    dm_qpos[arm_qadr[k]] += q_noise[i, 0, k]
                    dm_qvel[arm_dof[k]] += q_noise[i, 1, k]
                kinematics(m_ptr, dm_ptr)
                com_pos(m_ptr, dm_ptr)
                make_m(m_ptr, dm_ptr)
                com_vel(m_ptr, dm_ptr)
                passive(m_ptr, dm_ptr)
                rne(m_ptr, dm_ptr, 0, src_bias.ctypes.data)
            jac_site(m_ptr, dm_ptr, jac[0].ctypes.data, jac[3].ctypes.data, ee_site)
            jac_dot(m_ptr, dm_ptr, jacdot[0].ctypes.data, jacdot[3].ctypes.data, src_ee_pos.ctypes.data, ee_body)
            full_m(m_ptr, dm_ptr, mass.ctypes.data)
            for k in range(6):
                measured_wrench[k] = wrench[k] + ft_noise[i, k] if use_ft_noise else wrench[k]
            r = _impedance_kernel(
                src_ee_pos, src_ee_mat, jac, jacdot, src_qpos, src_qvel, mass, src_bias, src_passive,
                goal_pos, goal_mat, measured_wrench, kp, kd, md, posture, k_post, d_null, damping2, tau_limit, tau,
            )  # fmt: skip
            for k in range(act.shape[0]):
                ctrl[act[k]] = tau[k]
            step2(m_ptr, d_ptr)
            _wrench_kernel(s_force, s_torque, ft_mat, ft_pos, ee_pos, com, ximat, inertia_diag, origin, cvel,
                           cacc, hand_mass, wrench)
            if r > step_ratio:
                step_ratio = r
            if r > 1.0:
                saturated = True
            f = math.sqrt(wrench[0] ** 2 + wrench[1] ** 2 + wrench[2] ** 2)
            if f > peak:
                peak = f
            for k in range(track_qadr.shape[0]):
                if d_qpos[track_qadr[k]] > track_max[k]:
                    track_max[k] = d_qpos[track_qadr[k]]
        return step_ratio, saturated, peak

    return loop


def compiled_loop():
    """The compiled substep loop (built and JIT-compiled on first call in this process)."""
    global _LOOP
    if not HAVE_NUMBA:
        raise RuntimeError("the compiled substep loop needs numba")
    if _LOOP is None:
        _LOOP = _build()
    return _LOOP


class SubstepRunner:
    """Binds the compiled loop to one env's MjModel/MjData (and the measured-state MjData)."""

    def __init__(self, env) -> None:
        self.env = env
        self.loop = compiled_loop()
        self._bound_to = None

    def bind(self) -> None:
        env = self.env
        m, d, dm = env.model, env.data, env.measured.data
        arm, sensor, ctrl = env.arm, env.sensor, env.controller
        noisy = bool(env.joint_noise_std)
        src = dm if noisy else d
        hand = arm.hand_body
        fs, ts = sensor._fs, sensor._ts
        self._bound_to = (d, dm)
        self.static = (
            m._address, d._address, src._address, noisy,
            d.qpos, d.qvel, dm.qpos, dm.qvel, arm.qpos.astype(np.int64), arm.dof.astype(np.int64),
        )  # fmt: skip
        self.src = (
            src.site_xpos[arm.ee_site], src.site_xmat[arm.ee_site], src.qpos, src.qvel, src.qfrc_bias,
            src.qfrc_passive, ctrl._jac, ctrl._jacdot, ctrl._mass, arm.ee_site, int(m.site_bodyid[arm.ee_site]),
        )  # fmt: skip
        self.sense = (
            d.sensordata[fs], d.sensordata[ts], d.site_xmat[arm.ft_site], d.site_xpos[arm.ft_site],
            d.site_xpos[arm.ee_site], d.xipos[hand], d.ximat[hand], sensor.inertia_diag,
            d.subtree_com[sensor.root], d.cvel[hand], d.cacc[hand], sensor.mass,
        )  # fmt: skip
        self.ctrl_views = (d.ctrl, arm.actuator.astype(np.int64), ctrl.tau)
        self._empty_qnoise = np.zeros((1, 2, 7))
        self._empty_ftnoise = np.zeros((1, 6))

    def run(self, n: int, q_noise: np.ndarray | None, ft_noise: np.ndarray | None,
            track_qadr: np.ndarray, track_max: np.ndarray) -> tuple[float, bool, float]:
        env = self.env
        if self._bound_to is None or self._bound_to[0] is not env.data or self._bound_to[1] is not env.measured.data:
            self.bind()
        ctrl = env.controller
        g = ctrl.gains
        return self.loop(
            n, *self.static, self._empty_qnoise if q_noise is None else q_noise,
            *self.src, env.goal_pos, env.goal_mat, g.kp, g.kd, g.md, ctrl.posture, ctrl.posture_stiffness,
            ctrl.null_damping, ctrl.pinv_damping2, ctrl.torque_limits,
            *self.ctrl_views, *self.sense, env.wrench, env._measured_wrench,
            self._empty_ftnoise if ft_noise is None else ft_noise, ft_noise is not None, track_qadr, track_max,
        )  # fmt: skip

    def __getstate__(self):
        state = self.__dict__.copy()
        for key in ("loop", "static", "src", "sense", "ctrl_views"):
            state.pop(key, None)
        state["_bound_to"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.loop = compiled_loop()
