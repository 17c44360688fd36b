"""The substep loop compiled: ``frame_skip`` physics steps of [measure -> impedance law -> saturate -> step].

Each Python-level call costs about 1 us, as much as a fifth of a raw ``mj_step`` of this model, so the
whole loop runs in one numba function. It calls MuJoCo's C API (``mj_step1``, ``mj_step2``, and
for noisy joint sensing ``mj_kinematics`` ... ``mj_rne``) directly through ctypes on the raw
``MjModel``/``MjData`` pointers; J and Jdot qd come from MuJoCo's com-based motion axes and M y from its
sparse inertia (:func:`impedance_gym.controller.arm_jacobians`, ``arm_mass_times``, equal to
``mj_jacSite``/``mj_jacDot``/``mj_mulM`` to rounding), then the same compiled law and F/T kernels as the
controller's numba backend (``impedance_acceleration``, ``saturated_torque``,
:func:`impedance_gym.sensing._wrench_kernel`). ``InteractionEnv`` uses it when the controller backend
is ``"numba"``; the Python loop in ``InteractionEnv._simulate_python`` is the reference it is tested
against (``tests/test_substeps.py``).

The loop calls libmujoco through function addresses passed in at run time (an llvmlite ``inttoptr``
intrinsic), not through ctypes objects baked into the code, so numba can cache the compiled loop on disk:
the first process compiles it (a few seconds), later ones load it.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import mujoco
import numpy as np

from impedance_gym.controller import arm_jacobians, arm_mass_times, impedance_acceleration, saturated_torque
from impedance_gym.jit import HAVE_NUMBA, njit
from impedance_gym.sensing import _wrench_kernel

_FUNCTION_TABLE: np.ndarray | None = None


def _libmujoco() -> ctypes.CDLL:
    here = os.path.dirname(mujoco.__file__)
    patterns = ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll")
    candidates = sorted(path for pattern in patterns for path in glob.glob(os.path.join(here, pattern)))
    if not candidates:
        raise ImportError(f"libmujoco not found next to {mujoco.__file__}")
    return ctypes.CDLL(candidates[0])


# Indices of the MuJoCo functions in the address table passed to the loop.
_FUNCTIONS = ("mj_step1", "mj_step2", "mj_kinematics", "mj_comPos", "mj_makeM", "mj_comVel", "mj_passive", "mj_rne")
STEP1, STEP2, KINEMATICS, COM_POS, MAKE_M, COM_VEL, PASSIVE, RNE = range(len(_FUNCTIONS))


def function_table() -> np.ndarray:
    """Addresses of the libmujoco functions the loop calls (the same library the mujoco module uses)."""
    lib = _libmujoco()
    return np.array([ctypes.cast(getattr(lib, name), ctypes.c_void_p).value for name in _FUNCTIONS], dtype=np.int64)


if HAVE_NUMBA:
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def _call_md(typingctx, fn, m, d):
        """Call ``void fn(const mjModel*, mjData*)`` given integer addresses (keeps the loop cacheable)."""

        def codegen(context, builder, signature, args):
            vp = cgutils.voidptr_t
            fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
            ptr = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(ptr, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
            return context.get_dummy_value()

        return types.void(types.int64, types.int64, types.int64), codegen

    @intrinsic
    def _call_rne(typingctx, fn, m, d, flg_acc, result):
        """Call ``void mj_rne(const mjModel*, mjData*, int flg_acc, mjtNum* result)``."""

        def codegen(context, builder, signature, args):
            vp = cgutils.voidptr_t
            fnty = ir.FunctionType(ir.VoidType(), [vp, vp, ir.IntType(32), vp])
            ptr = builder.inttoptr(args[0], fnty.as_pointer())
            flag = builder.trunc(args[3], ir.IntType(32))
            builder.call(ptr, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp), flag,
                               builder.inttoptr(args[4], vp)])
            return context.get_dummy_value()

        return types.void(types.int64, types.int64, types.int64, types.int64, types.int64), codegen
else:  # pragma: no cover - the compiled loop is only used with numba
    _call_md = _call_rne = None


@njit(cache=True)
def substep_loop(
    n, fns, m_ptr, d_ptr, dm_ptr, noisy,
    d_qpos, d_qvel, dm_qpos, dm_qvel, arm_qadr, arm_dof, q_noise,
    src_ee_pos, src_ee_mat, src_qpos, src_qvel, src_bias, src_passive,
    src_cdof, src_cdof_dot, src_cvel_body, src_origin, src_m, m_rownnz, m_rowadr, m_colind, jac, jdq,
    goal_pos, goal_mat, kp, kd, md, posture, k_post, d_null, damping2, tau_limit,
    ctrl, act, tau,
    s_force, s_torque, ft_mat, ft_pos, ee_pos, com, ximat, inertia_diag, origin, cvel, cacc, hand_mass,
    wrench, measured_wrench, ft_noise, use_ft_noise, track_qadr, track_max, warning_counts, bad_warnings,
):  # fmt: skip
    """n physics steps; returns (max torque ratio, saturated, peak force, unstable)."""
    step_ratio = 0.0
    saturated = False
    peak = 0.0
    nv = d_qvel.shape[0]
    y = np.empty(7)
    my = np.empty(7)
    for i in range(n):
        _call_md(fns[STEP1], m_ptr, d_ptr)
        if noisy:
            for k in range(d_qpos.shape[0]):
                dm_qpos[k] = d_qpos[k]
            for k in range(nv):
                dm_qvel[k] = d_qvel[k]
            for k in range(arm_qadr.shape[0]):
                dm_qpos[arm_qadr[k]] += q_noise[i, 0, k]
                dm_qvel[arm_dof[k]] += q_noise[i, 1, k]
            _call_md(fns[KINEMATICS], m_ptr, dm_ptr)
            _call_md(fns[COM_POS], m_ptr, dm_ptr)
            _call_md(fns[MAKE_M], m_ptr, dm_ptr)
            _call_md(fns[COM_VEL], m_ptr, dm_ptr)
            _call_md(fns[PASSIVE], m_ptr, dm_ptr)
            _call_rne(fns[RNE], m_ptr, dm_ptr, 0, src_bias.ctypes.data)
        arm_jacobians(src_ee_pos, src_cdof, src_cdof_dot, src_cvel_body, src_origin, src_qvel, jac, jdq)
        for k in range(6):
            measured_wrench[k] = wrench[k] + ft_noise[i, k] if use_ft_noise else wrench[k]
        impedance_acceleration(src_ee_pos, src_ee_mat, jac, jdq, src_qpos, src_qvel, goal_pos, goal_mat,
                               measured_wrench, kp, kd, md, posture, k_post, d_null, damping2, y)
        arm_mass_times(src_m, m_rownnz, m_rowadr, m_colind, y, my)
        r = saturated_torque(my, src_bias, src_passive, jac, measured_wrench, tau_limit, tau)
        for k in range(act.shape[0]):
            ctrl[act[k]] = tau[k]
        _call_md(fns[STEP2], m_ptr, d_ptr)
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
        if not state_is_sane(d_qpos, d_qvel, warning_counts, bad_warnings):
            return step_ratio, saturated, peak, True
    # after mj_step2 the kinematics lag the integrated state: refresh them for the observation
    _call_md(fns[KINEMATICS], m_ptr, d_ptr)
    _call_md(fns[COM_POS], m_ptr, d_ptr)
    _call_md(fns[COM_VEL], m_ptr, d_ptr)
    return step_ratio, saturated, peak, False


BAD_STATE_WARNINGS = np.array([int(w) for w in (
    mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)])


@njit(cache=True)
def state_is_sane(qpos, qvel, warning_counts, bad_warnings) -> bool:
    """False after NaN/Inf in the state or a MuJoCo bad-qacc/qvel/qpos warning (MuJoCo then resets the data)."""
    for w in bad_warnings:
        if warning_counts[w] > 0:
            return False
    total = 0.0
    for v in qpos:
        total += v
    for v in qvel:
        total += v
    return math.isfinite(total)


def _dof_chain(model: mujoco.MjModel, body: int) -> list[int]:
    """The dofs that move ``body``, root first (what mj_jacSite's nonzero columns are)."""
    dof = int(model.body_dofadr[body]) + int(model.body_dofnum[body]) - 1
    while dof < 0 and body > 0:  # a body without joints: start from its parent's last dof
        body = int(model.body_parentid[body])
        dof = int(model.body_dofadr[body]) + int(model.body_dofnum[body]) - 1
    chain = []
    while dof >= 0:
        chain.append(dof)
        dof = int(model.dof_parentid[dof])
    return chain[::-1]


def mujoco_functions() -> np.ndarray:
    """The address table for :func:`substep_loop` (looked up once per process)."""
    global _FUNCTION_TABLE
    if not HAVE_NUMBA:
        raise RuntimeError("the compiled substep loop needs numba")
    if _FUNCTION_TABLE is None:
        _FUNCTION_TABLE = function_table()
    return _FUNCTION_TABLE


class SubstepRunner:
    """Binds the compiled loop to one env's MjModel/MjData (and the measured-state MjData)."""

    def __init__(self, env) -> None:
        self.env = env
        self.functions = mujoco_functions()
        self._bound_to = None

    def bind(self) -> None:
        env = self.env
        m, d, dm = env.model, env.data, env.measured.data
        arm, sensor, ctrl = env.arm, env.sensor, env.controller
        noisy = bool(env.joint_noise_std)
        src = dm if noisy else d
        self._bound_to = (d, dm)
        self.static = (
            m._address, d._address, src._address, noisy,
            d.qpos, d.qvel, dm.qpos, dm.qvel, arm.qpos.astype(np.int64), arm.dof.astype(np.int64),
        )  # fmt: skip
        ee_body = int(m.site_bodyid[arm.ee_site])
        if _dof_chain(m, ee_body) != list(range(7)):
            raise ValueError("the compiled loop needs the hand's dof chain to be exactly the arm's dofs 0..6")
        # the same views the controller's and the sensor's compiled entry points use, in the loop's order
        self.src = (*ctrl.views(src), m.M_rownnz, m.M_rowadr, m.M_colind, ctrl._jac, ctrl._jdq)
        self.sense = sensor.views(d)
        self.ctrl_views = (d.ctrl, arm.actuator.astype(np.int64), ctrl.tau)
        self.warnings = (d.warning.number, BAD_STATE_WARNINGS)
        self._empty_qnoise = np.zeros((1, 2, 7))
        self._empty_ftnoise = np.zeros((1, 6))

    def run(self, n: int, q_noise: np.ndarray | None, ft_noise: np.ndarray | None,
            track_qadr: np.ndarray, track_max: np.ndarray) -> tuple[float, bool, float, bool]:
        """Run n physics steps; returns (max torque ratio, saturated, peak force, unstable)."""
        env = self.env
        if self._bound_to is None or self._bound_to[0] is not env.data or self._bound_to[1] is not env.measured.data:
            self.bind()
        ctrl = env.controller
        g = ctrl.gains
        return substep_loop(
            n, self.functions, *self.static, self._empty_qnoise if q_noise is None else q_noise,
            *self.src, env.goal_pos, env.goal_mat, g.kp, g.kd, g.md, ctrl.posture, ctrl.posture_stiffness,
            ctrl.null_damping, ctrl.pinv_damping2, ctrl.torque_limits,
            *self.ctrl_views, *self.sense, env.wrench, env._measured_wrench,
            self._empty_ftnoise if ft_noise is None else ft_noise, ft_noise is not None, track_qadr, track_max,
            *self.warnings,
        )  # fmt: skip

    def __getstate__(self):
        state = self.__dict__.copy()
        for key in ("functions", "static", "src", "sense", "ctrl_views", "warnings"):
            state.pop(key, None)
        state["_bound_to"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.functions = mujoco_functions()
