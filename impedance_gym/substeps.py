"""The substep loop compiled: ``frame_skip`` physics steps of [measure -> impedance law -> saturate -> step].

Each Python-level call costs about 1 us, as much as a fifth of a raw ``mj_step`` of this model, so the
whole loop runs in one numba function. It calls MuJoCo's C API (``mj_step1``, ``mj_step2``, and
for noisy joint sensing ``mj_kinematics`` ... ``mj_rne``) directly through ctypes on the raw
``MjModel``/``MjData`` pointers; J and Jdot qd come from MuJoCo's com-based motion axes and M y from its
sparse inertia (:func:`impedance_gym.controller.arm_jacobians`, ``arm_mass_times``, equal to
``mj_jacSite``/``mj_jacDot``/``mj_mulM`` to rounding), then the same compiled law and F/T kernels as the
controller's numba backend (``impedance_acceleration``, ``saturated_torque``,
:func:`impedance_gym.sensing._wrench_kernel`). :class:`impedance_gym.simulation.Simulation` uses it when the controller
backend is ``"numba"``; its Python loop (``Simulation._run_python``) is the reference it is tested against
(``tests/test_substeps.py``). The loop binds named tuples of arrays (:class:`Handles`, :class:`ArmState`,
:class:`LawArrays`, :class:`SensorArrays`, :class:`Monitors`), never an env object.

The loop calls libmujoco through function addresses passed in at run time (an llvmlite ``inttoptr``
intrinsic), not through ctypes objects baked into the code, so numba can cache the compiled loop on disk:
the first process compiles it (a few seconds), later ones load it.
"""

from __future__ import annotations

import ctypes
import glob
import inspect
import math
import os
import weakref
from typing import NamedTuple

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


class Handles(NamedTuple):
    """libmujoco function addresses and the raw model/data pointers the loop calls them with."""

    fns: np.ndarray  # (len(_FUNCTIONS),) int64 addresses
    model: int
    data: int
    source: int  # the MjData the law reads: the measured one with joint noise, else ``data``
    noisy: bool


class ArmState(NamedTuple):
    """The true state, the measured-state copy and the arm's addresses in them."""

    qpos: np.ndarray
    qvel: np.ndarray
    measured_qpos: np.ndarray
    measured_qvel: np.ndarray
    arm_qadr: np.ndarray
    arm_dof: np.ndarray


class LawArrays(NamedTuple):
    """What the impedance law reads (from the source MjData) and writes; see ImpedanceController.views."""

    ee_pos: np.ndarray
    ee_mat: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    bias: np.ndarray
    passive: np.ndarray
    cdof: np.ndarray
    cdof_dot: np.ndarray
    cvel_body: np.ndarray
    origin: np.ndarray
    mass_sparse: np.ndarray
    m_rownnz: np.ndarray
    m_rowadr: np.ndarray
    m_colind: np.ndarray
    jac: np.ndarray
    jdq: np.ndarray
    goal_pos: np.ndarray
    goal_mat: np.ndarray
    posture: np.ndarray
    posture_stiffness: float
    null_damping: float
    pinv_damping2: float
    torque_limits: np.ndarray
    ctrl: np.ndarray
    actuators: np.ndarray
    tau: np.ndarray


class SensorArrays(NamedTuple):
    """What the wrist F/T compensation reads (see WristForceTorqueSensor.views) and the wrench buffers."""

    force: np.ndarray
    torque: np.ndarray
    ft_mat: np.ndarray
    ft_pos: np.ndarray
    ee_pos: np.ndarray
    com: np.ndarray
    ximat: np.ndarray
    inertia_diag: np.ndarray
    origin: np.ndarray
    cvel: np.ndarray
    cacc: np.ndarray
    hand_mass: float
    wrench: np.ndarray  # noise-free h_e, written every physics step
    measured_wrench: np.ndarray  # what the law sees: wrench + F/T noise


class Monitors(NamedTuple):
    """Running maxima of tracked task joints and MuJoCo's warning counters."""

    track_qadr: np.ndarray
    track_max: np.ndarray
    warning_counts: np.ndarray
    bad_warnings: np.ndarray


@njit(cache=True)
def substep_loop(  # the fields of Handles, ArmState, LawArrays, (kp, kd, md), SensorArrays, Monitors, in order
    n, fns, m_ptr, d_ptr, dm_ptr, noisy,
    d_qpos, d_qvel, dm_qpos, dm_qvel, arm_qadr, arm_dof,
    src_ee_pos, src_ee_mat, src_qpos, src_qvel, src_bias, src_passive,
    src_cdof, src_cdof_dot, src_cvel_body, src_origin, src_m, m_rownnz, m_rowadr, m_colind, jac, jdq,
    goal_pos, goal_mat, posture, k_post, d_null, damping2, tau_limit, ctrl, act, tau, kp, kd, md,
    s_force, s_torque, ft_mat, ft_pos, ee_pos, com, ximat, inertia_diag, origin, cvel, cacc, hand_mass,
    wrench, measured_wrench, track_qadr, track_max, warning_counts, bad_warnings, q_noise, ft_noise, use_ft_noise,
):  # fmt: skip
    """n physics steps; returns (max torque ratio, saturated, peak force, unstable).

    The arguments are the named tuples' fields, flattened in :meth:`CompiledLoop.bind` (numba types a
    named tuple of arrays slowly at every call, and the loop ran 8 % slower on their fields).
    """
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


# the loop's parameters are the named tuples' fields in order: a field added to one must be added there too
_N_FIELDS = sum(len(t._fields) for t in (Handles, ArmState, LawArrays, SensorArrays, Monitors)) + 3
if len(inspect.signature(getattr(substep_loop, "py_func", substep_loop)).parameters) != _N_FIELDS + 4:
    raise ImportError("substep_loop's parameters no longer match the named tuples' fields")


# MuJoCo's warnings after which it resets the data (bad ctrl included: a NaN torque is zeroed, not applied)
BAD_STATE_WARNINGS = np.array([int(w) for w in (
    mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADCTRL)])


@njit(cache=True)
def state_is_sane(qpos, qvel, warning_counts, bad_warnings) -> bool:
    """False after NaN/Inf in the state or a MuJoCo bad-qacc/qvel/qpos/ctrl warning (MuJoCo then resets)."""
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


class CompiledLoop:
    """The compiled loop bound to one simulation's arrays (named structures, rebuilt when the MjData changes).

    ``parts`` is the :class:`impedance_gym.simulation.Simulation` (model, data, measured state, controller,
    sensor and buffers); the loop itself only ever sees the named tuples built here.
    """

    def __init__(self, parts) -> None:
        self._parts = weakref.ref(parts)  # the simulation owns this loop: no reference cycle back to it
        self.functions = mujoco_functions()
        self._bound_to = None

    @property
    def parts(self):
        return self._parts()

    def bind(self) -> None:
        p = self.parts
        m, d, dm = p.model, p.data, p.measured.data
        arm, sensor, ctrl = p.arm, p.sensor, p.controller
        ee_body = int(m.site_bodyid[arm.ee_site])
        if _dof_chain(m, ee_body) != list(range(7)):
            raise ValueError("the compiled loop needs the hand's dof chain to be exactly the arm's dofs 0..6")
        src = dm if p.noisy else d
        self._bound_to = (d, dm)
        self.handles = Handles(self.functions, m._address, d._address, src._address, p.noisy)
        self.state = ArmState(d.qpos, d.qvel, dm.qpos, dm.qvel, arm.qpos.astype(np.int64), arm.dof.astype(np.int64))
        self.law = LawArrays(
            *ctrl.views(src), m.M_rownnz, m.M_rowadr, m.M_colind, ctrl.jacobian_buffer, ctrl.jdq_buffer,
            p.goal_pos, p.goal_mat, ctrl.posture, ctrl.posture_stiffness, ctrl.null_damping, ctrl.pinv_damping2,
            ctrl.torque_limits, d.ctrl, arm.actuator.astype(np.int64), ctrl.tau,
        )  # fmt: skip
        self.sense = SensorArrays(*sensor.views(d), p.wrench, p.measured_wrench)
        self.monitors = Monitors(p.tracked_qpos, p.qpos_max, d.warning.number, BAD_STATE_WARNINGS)
        self._empty_qnoise = np.zeros((1, 2, 7))
        self._empty_ftnoise = np.zeros((1, 6))
        self._before_gains = (*self.handles, *self.state, *self.law)
        self._after_gains = (*self.sense, *self.monitors)
        self._entry = self._compiled_entry()

    def _compiled_entry(self):
        """The compiled loop's entry point for these argument types, resolved once per binding.

        numba's dispatcher types every argument on every call (~60 of them); the entry point of the already
        typed overload skips that and only unboxes them.
        """
        from numba import typeof

        g = self.parts.controller.gains
        sample = (1, *self._before_gains, g.kp, g.kd, g.md, *self._after_gains, self._empty_qnoise,
                  self._empty_ftnoise, False)  # fmt: skip
        signature = tuple(typeof(a) for a in sample)
        substep_loop.compile(signature)
        return substep_loop.overloads[signature].entry_point

    def run(self, n: int, q_noise: np.ndarray | None, ft_noise: np.ndarray | None) -> tuple[float, bool, float, bool]:
        """Run n physics steps; returns (max torque ratio, saturated, peak force, unstable)."""
        p = self.parts
        if (self._bound_to is None or self._bound_to[0] is not p.data or self._bound_to[1] is not p.measured.data
                or self.monitors.track_max is not p.qpos_max):  # fmt: skip
            self.bind()
        g = p.controller.gains
        return self._entry(
            n, *self._before_gains, g.kp, g.kd, g.md, *self._after_gains,
            self._empty_qnoise if q_noise is None else q_noise,
            self._empty_ftnoise if ft_noise is None else ft_noise, ft_noise is not None,
        )  # fmt: skip
