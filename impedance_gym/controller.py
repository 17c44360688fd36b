"""Fixed-stiffness task-space impedance control (seed thesis, Algorithms 2-3).

The law, evaluated on the *measured* state every physics step::

    y = J_A^+ M_d^-1 (M_d xdd_d + K_D xt_dot + K_P xt - M_d Jdot_A qd - h_A) + N (k_post (q_post - q) - d_null qd)
    u = B y + C + G - tau_passive + J^T h_e,   then saturated at the Baxter peak torques

* ``xt = x_d - x_e`` is the pose error: position error, and for the orientation either the
  unit-quaternion error ``2 vec(q_d (x) q_e*)`` (default, world frame; the factor 2 makes the
  small-angle rotational stiffness K_P per radian) or the ZYX-Euler difference ``phi_d - phi_e``
  (``orientation="euler"``), in which case ``J_A = Abar J`` and ``h_A = Abar^-T h_e`` (thesis §3.2, §3.4).
* The goal moves in steps at the policy rate, so ``xd_d = xdd_d = 0`` inside a physics step.
* ``h_e`` is the wrench the hand exerts on the environment at the controlled point (force, moment),
  world frame, as the compensated wrist F/T sensor reads it (:mod:`impedance_gym.sensing`).
  With exact dynamics the closed loop is ``M_d xt_dd + K_D xt_dot + K_P xt = h_A``; at rest
  ``K_P xt = h_e``.
* ``J_A^+`` is a damped pseudo-inverse ``J^T (J J^T + lambda^2 I)^-1`` (lambda = 1e-3: negligible away
  from singularities, bounded near them). The thesis uses the plain pseudo-inverse.
* The 7-DOF arm has one redundant direction the thesis leaves free; ``N = I - J^+ J`` projects a weak
  posture spring and damper into it (zero effect on the task-space dynamics, since J N = 0 up to the
  pseudo-inverse damping) so the elbow does not drift over long episodes.
* ``M_d`` is not given in the thesis: we use ``M_d = I_6`` (kg, kg m^2). With K_P = 150 and K_D = 22.5
  that is a natural frequency of 12.2 rad/s and a damping ratio of 0.92 on every axis.
* B, C + G and the passive joint damping come from MuJoCo (``mj_fullM``, ``qfrc_bias``,
  ``qfrc_passive``) on the MjData the controller is given, J and Jdot from ``mj_jacSite`` / ``mj_jacDot``
  (exact Jdot, no finite differences). In noisy modes that MjData holds the measured state.

Two implementations give the same torques: a readable numpy one (``backend="numpy"``, also the only
one with the Euler variant) and a numba kernel doing all the linear algebra in one call
(``backend="numba"``, the default when numba is installed). ``tests/test_controller.py`` checks they agree.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import mujoco
import numpy as np

from impedance_gym import se3
from impedance_gym.jit import HAVE_NUMBA, njit
from impedance_gym.robot import READY_QPOS, TORQUE_LIMITS, ArmIndices, DataViews
from impedance_gym.se3_scalar import quat_from_mat9

ORIENTATION_MODES = ("quaternion", "euler")
_WARNED: list[bool] = []


def _warn_no_numba() -> None:
    if not _WARNED:
        _WARNED.append(True)
        warnings.warn("numba is not installed: using the pure-numpy impedance law and substep loop, about 8x "
                      "slower (pip install 'impedance-gym[fast]')", RuntimeWarning, stacklevel=3)
BACKENDS = ("numba", "numpy")
N_ARM = 7


@dataclass(frozen=True)
class ImpedanceGains:
    """Diagonal impedance: stiffness K_P, damping K_D, desired inertia M_d, each a 6-vector (lin, ang)."""

    kp: np.ndarray = field(default_factory=lambda: np.full(6, 150.0))
    kd: np.ndarray = field(default_factory=lambda: np.full(6, 22.5))
    md: np.ndarray = field(default_factory=lambda: np.ones(6))

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "md"):
            value = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (6,)).copy()
            if not np.all(np.isfinite(value)) or np.any(value < 0) or (name == "md" and np.any(value <= 0)):
                raise ValueError(f"ImpedanceGains.{name} must be finite and positive, got {value}")
            object.__setattr__(self, name, value)

    @property
    def damping_ratio(self) -> np.ndarray:
        return self.kd / (2.0 * np.sqrt(self.kp * self.md))

    def scaled_stiffness(self, scale: np.ndarray) -> ImpedanceGains:
        """Gains with K_P scaled per axis and K_D following at this gain set's damping ratio."""
        kp = self.kp * scale
        return ImpedanceGains(kp=kp, kd=2.0 * self.damping_ratio * np.sqrt(kp * self.md), md=self.md)


@njit(cache=True)
def impedance_acceleration(
    ee_pos, ee_mat, jac, jdq, qpos, qvel, goal_pos, goal_mat, wrench, kp, kd, md,
    q_posture, k_posture, d_null, damping2, y_out,
):  # fmt: skip
    """Joint acceleration command y (7,) of the quaternion-error law, all linear algebra in loops.

    ``jac`` (6, >=7) holds [J_p; J_r] for the arm's 7 dofs in its first columns, ``jdq`` is Jdot qd (6,).
    """
    n = N_ARM
    # orientation error: quaternion of R_d R_e^T (scalar part >= 0), vector part times 2
    r = np.empty(9)
    for i in range(3):
        for j in range(3):
            r[3 * i + j] = (
                goal_mat[3 * i] * ee_mat[3 * j]
                + goal_mat[3 * i + 1] * ee_mat[3 * j + 1]
                + goal_mat[3 * i + 2] * ee_mat[3 * j + 2]
            )
    q_err = quat_from_mat9(r)
    err = np.empty(6)
    err[0] = goal_pos[0] - ee_pos[0]
    err[1] = goal_pos[1] - ee_pos[1]
    err[2] = goal_pos[2] - ee_pos[2]
    err[3] = 2.0 * q_err[1]
    err[4] = 2.0 * q_err[2]
    err[5] = 2.0 * q_err[3]
    # task acceleration a = M_d^-1 (K_P xt - K_D xdot - h) - Jdot qd
    acc = np.empty(6)
    for i in range(6):
        xdot = 0.0
        for k in range(n):
            xdot += jac[i, k] * qvel[k]
        acc[i] = (kp[i] * err[i] - kd[i] * xdot - wrench[i]) / md[i] - jdq[i]
    # A = J J^T + lambda^2 I, Cholesky in place
    a = np.empty((6, 6))
    for i in range(6):
        for j in range(i + 1):
            v = 0.0
            for k in range(n):
                v += jac[i, k] * jac[j, k]
            a[i, j] = v
    for i in range(6):
        a[i, i] += damping2
    for j in range(6):
        v = a[j, j]
        for k in range(j):
            v -= a[j, k] * a[j, k]
        a[j, j] = math.sqrt(v)
        for i in range(j + 1, 6):
            v = a[i, j]
            for k in range(j):
                v -= a[i, k] * a[j, k]
            a[i, j] = v / a[j, j]
    # null-space reference z, and rhs = acc - J z (so that y = z + J^T A^-1 (acc - J z))
    zq = np.empty(n)
    for k in range(n):
        zq[k] = k_posture * (q_posture[k] - qpos[k]) - d_null * qvel[k]
    rhs = np.empty(6)
    for i in range(6):
        v = acc[i]
        for k in range(n):
            v -= jac[i, k] * zq[k]
        rhs[i] = v
    for i in range(6):  # forward substitution L w = rhs
        v = rhs[i]
        for k in range(i):
            v -= a[i, k] * rhs[k]
        rhs[i] = v / a[i, i]
    for i in range(5, -1, -1):  # back substitution L^T w = ...
        v = rhs[i]
        for k in range(i + 1, 6):
            v -= a[k, i] * rhs[k]
        rhs[i] = v / a[i, i]
    for k in range(n):
        v = zq[k]
        for i in range(6):
            v += jac[i, k] * rhs[i]
        y_out[k] = v


@njit(cache=True)
def saturated_torque(my, bias, passive, jac, wrench, tau_limit, tau_out):
    """tau = M y + C + G - tau_passive + J^T h_e (``my`` = M y), clipped at the limits; returns max |tau|/limit."""
    ratio = 0.0
    for k in range(N_ARM):
        v = my[k] + bias[k] - passive[k]
        for i in range(6):
            v += jac[i, k] * wrench[i]
        lim = tau_limit[k]
        rk = abs(v) / lim
        if rk > ratio:
            ratio = rk
        tau_out[k] = min(max(v, -lim), lim)
    return ratio


@njit(cache=True)
def arm_jacobians(point, cdof, cdof_dot, body_cvel, origin, qvel, jac_out, jdq_out):
    """J = [J_p; J_r] (6, 7) and Jdot qd (6,) of a point on a body whose dof chain is the arm's 7 dofs.

    Same as ``mj_jacSite`` / ``mj_jacDot`` (MuJoCo engine_support.c) from the com-based motion axes
    ``cdof``/``cdof_dot`` (rows [angular, linear] at ``origin`` = subtree_com of the tree's root) and the
    body's com-based velocity ``body_cvel``; tested against them in tests/test_substeps.py.
    """
    ox, oy, oz = point[0] - origin[0], point[1] - origin[1], point[2] - origin[2]
    # linear velocity of the point itself: v_o + w x offset
    w0, w1, w2 = body_cvel[0], body_cvel[1], body_cvel[2]
    pv0 = body_cvel[3] + w1 * oz - w2 * oy
    pv1 = body_cvel[4] + w2 * ox - w0 * oz
    pv2 = body_cvel[5] + w0 * oy - w1 * ox
    for i in range(6):
        jdq_out[i] = 0.0
    for k in range(N_ARM):
        a0, a1, a2 = cdof[k, 0], cdof[k, 1], cdof[k, 2]
        jac_out[0, k] = cdof[k, 3] + a1 * oz - a2 * oy
        jac_out[1, k] = cdof[k, 4] + a2 * ox - a0 * oz
        jac_out[2, k] = cdof[k, 5] + a0 * oy - a1 * ox
        jac_out[3, k] = a0
        jac_out[4, k] = a1
        jac_out[5, k] = a2
        b0, b1, b2 = cdof_dot[k, 0], cdof_dot[k, 1], cdof_dot[k, 2]
        qd = qvel[k]
        jdq_out[0] += (cdof_dot[k, 3] + b1 * oz - b2 * oy + a1 * pv2 - a2 * pv1) * qd
        jdq_out[1] += (cdof_dot[k, 4] + b2 * ox - b0 * oz + a2 * pv0 - a0 * pv2) * qd
        jdq_out[2] += (cdof_dot[k, 5] + b0 * oy - b1 * ox + a0 * pv1 - a1 * pv0) * qd
        jdq_out[3] += b0 * qd
        jdq_out[4] += b1 * qd
        jdq_out[5] += b2 * qd


@njit(cache=True)
def arm_mass_times(values, rownnz, rowadr, colind, y, out):
    """out = M[:7, :7] y from MuJoCo's sparse inertia d.M (lower triangle, CSR, diagonal last in each row)."""
    for k in range(N_ARM):
        out[k] = 0.0
    for i in range(N_ARM):
        start = rowadr[i]
        for p in range(start, start + rownnz[i]):
            j = colind[p]
            out[i] += values[p] * y[j]
            if j != i:
                out[j] += values[p] * y[i]


class ImpedanceController(DataViews):
    """Computes saturated joint torques for a desired end-effector pose (see the module docstring).

    ``torque(data, ...)`` reads everything from ``data`` (the true MjData, or a second one holding the
    measured state), which must have fresh kinematics, velocities, mass matrix and bias forces -- as
    after ``mj_step1`` or ``mj_forward``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        arm: ArmIndices,
        gains: ImpedanceGains | None = None,
        *,
        orientation: str = "quaternion",
        backend: str | None = None,
        posture: np.ndarray | None = None,
        posture_stiffness: float = 2.0,
        null_damping: float = 2.0,
        pinv_damping: float = 1e-3,
        torque_limits: np.ndarray = TORQUE_LIMITS,
    ) -> None:
        if orientation not in ORIENTATION_MODES:
            raise ValueError(f"orientation must be one of {ORIENTATION_MODES}, got {orientation!r}")
        if backend is None:
            backend = "numba" if HAVE_NUMBA and orientation == "quaternion" else "numpy"
            if not HAVE_NUMBA:
                _warn_no_numba()
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if backend == "numba" and not HAVE_NUMBA:
            raise ValueError("backend='numba' needs the numba package (pip install 'impedance-gym[fast]')")
        if backend == "numba" and orientation != "quaternion":
            raise ValueError("the numba kernel implements the quaternion error only; use backend='numpy'")
        self.model = model
        self.arm = arm
        self.gains = gains if gains is not None else ImpedanceGains()
        self.orientation = orientation
        self.backend = backend
        self.posture = np.array(READY_QPOS if posture is None else posture, dtype=float)
        self.posture_stiffness = float(posture_stiffness)
        self.null_damping = float(null_damping)
        self.pinv_damping2 = float(pinv_damping) ** 2
        self.torque_limits = np.asarray(torque_limits, dtype=float)
        nv = model.nv
        self._jac = np.zeros((6, nv))  # numpy path: MuJoCo's full-width J; compiled path: first 7 columns
        self._jacdot = np.zeros((6, nv))
        self._mass = np.zeros((nv, nv))
        self._jdq = np.zeros(6)
        self._y = np.zeros(N_ARM)
        self._my = np.zeros(N_ARM)
        self.tau = np.zeros(N_ARM)  # last saturated command
        self.max_torque_ratio = 0.0  # last max |tau_i| / limit_i before saturation

    @property
    def jacobian_buffer(self) -> np.ndarray:
        """(6, nv) scratch for J (the compiled paths fill its first 7 columns)."""
        return self._jac

    @property
    def jdq_buffer(self) -> np.ndarray:
        """(6,) scratch for Jdot qd."""
        return self._jdq

    def _make_views(self, data: mujoco.MjData) -> tuple:
        m, site = self.model, self.arm.ee_site
        body = int(m.site_bodyid[site])
        return (data.site_xpos[site], data.site_xmat[site], data.qpos, data.qvel, data.qfrc_bias,
                data.qfrc_passive, data.cdof, data.cdof_dot, data.cvel[body],
                data.subtree_com[m.body_rootid[body]], data.M)

    # -- the hot path -----------------------------------------------------------------------------
    def torque(self, data: mujoco.MjData, goal_pos: np.ndarray, goal_mat: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """Saturated torques (7,) for goal position (3,), goal rotation matrix (9,) and measured h_e (6,)."""
        if self.backend == "numpy":
            return self._torque_numpy(data, goal_pos, goal_mat, wrench)
        m, g = self.model, self.gains
        ee_pos, ee_mat, qpos, qvel, bias, passive, cdof, cdof_dot, cvel, origin, sparse_m = self.views(data)
        arm_jacobians(ee_pos, cdof, cdof_dot, cvel, origin, qvel, self._jac, self._jdq)
        impedance_acceleration(ee_pos, ee_mat, self._jac, self._jdq, qpos, qvel, goal_pos, goal_mat, wrench,
                               g.kp, g.kd, g.md, self.posture, self.posture_stiffness, self.null_damping,
                               self.pinv_damping2, self._y)
        arm_mass_times(sparse_m, m.M_rownnz, m.M_rowadr, m.M_colind, self._y, self._my)
        self.max_torque_ratio = saturated_torque(self._my, bias, passive, self._jac, wrench, self.torque_limits,
                                                 self.tau)
        return self.tau

    # -- readable reference implementation -------------------------------------------------------
    def _torque_numpy(self, data, goal_pos, goal_mat, wrench) -> np.ndarray:
        m, g, site = self.model, self.gains, self.arm.ee_site
        mujoco.mj_jacSite(m, data, self._jac[:3], self._jac[3:], site)
        mujoco.mj_jacDot(m, data, self._jacdot[:3], self._jacdot[3:], data.site_xpos[site], m.site_bodyid[site])
        mujoco.mj_fullM(m, data, self._mass)
        jac = self._jac[:, :N_ARM]
        jacdot = self._jacdot[:, :N_ARM]
        q, qd = data.qpos[:N_ARM], data.qvel[:N_ARM]
        ee_mat = data.site_xmat[site].reshape(3, 3)
        goal_mat = np.asarray(goal_mat).reshape(3, 3)
        err = np.empty(6)
        err[:3] = goal_pos - data.site_xpos[site]
        if self.orientation == "quaternion":
            err[3:] = se3.quat_error(se3.quat_from_matrix(goal_mat), se3.quat_from_matrix(ee_mat))
            jac_a, jacdot_qd, wrench_a = jac, jacdot @ qd, wrench
        else:
            phi_e = se3.euler_zyx_from_matrix(ee_mat)
            err[3:] = _wrap_angle(se3.euler_zyx_from_matrix(goal_mat) - phi_e)
            abar = se3.analytic_jacobian_map(phi_e)
            phi_dot = abar[3:, 3:] @ (jac[3:] @ qd)
            abar_dot = np.zeros((6, 6))
            abar_dot[3:, 3:] = se3.euler_zyx_rate_matrix_inv_dot(phi_e, phi_dot)
            jac_a = abar @ jac
            jacdot_qd = abar_dot @ (jac @ qd) + abar @ (jacdot @ qd)
            wrench_a = np.linalg.solve(abar.T, wrench)
        acc = (g.kp * err - g.kd * (jac_a @ qd) - wrench_a) / g.md - jacdot_qd
        pinv = jac_a.T @ np.linalg.inv(jac_a @ jac_a.T + self.pinv_damping2 * np.eye(6))
        z = self.posture_stiffness * (self.posture - q) - self.null_damping * qd
        y = pinv @ acc + (np.eye(N_ARM) - pinv @ jac_a) @ z
        mass = self._mass[:N_ARM, :N_ARM]
        tau = mass @ y + data.qfrc_bias[:N_ARM] - data.qfrc_passive[:N_ARM] + jac.T @ wrench
        ratio = np.abs(tau) / self.torque_limits
        self.max_torque_ratio = float(ratio.max())
        self.tau[:] = np.clip(tau, -self.torque_limits, self.torque_limits)
        return self.tau


def _wrap_angle(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi
