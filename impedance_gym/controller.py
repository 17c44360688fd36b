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
from impedance_gym.robot import READY_QPOS, TORQUE_LIMITS, ArmIndices

try:  # numba is optional: it compiles the per-physics-step kernel
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        def wrap(fn):
            return fn

        return wrap if not args or not callable(args[0]) else args[0]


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


@njit(cache=True, fastmath=False)
def _impedance_kernel(
    ee_pos, ee_mat, jac, jacdot, qpos, qvel, mass, bias, passive,
    goal_pos, goal_mat, wrench, kp, kd, md, q_posture, k_posture, d_null, damping2, tau_limit, tau_out,
):  # fmt: skip
    """Quaternion-error impedance law, all linear algebra in one compiled call. Returns max |tau|/limit."""
    n = N_ARM
    # orientation error: quaternion of R_d R_e^T (Shepperd), scalar part >= 0, times 2
    r = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            r[i, j] = (
                goal_mat[3 * i] * ee_mat[3 * j]
                + goal_mat[3 * i + 1] * ee_mat[3 * j + 1]
                + goal_mat[3 * i + 2] * ee_mat[3 * j + 2]
            )
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        w = 0.25 * s
        x = (r[2, 1] - r[1, 2]) / s
        y = (r[0, 2] - r[2, 0]) / s
        z = (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        w = (r[2, 1] - r[1, 2]) / s
        x = 0.25 * s
        y = (r[0, 1] + r[1, 0]) / s
        z = (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        w = (r[0, 2] - r[2, 0]) / s
        x = (r[0, 1] + r[1, 0]) / s
        y = 0.25 * s
        z = (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        w = (r[1, 0] - r[0, 1]) / s
        x = (r[0, 2] + r[2, 0]) / s
        y = (r[1, 2] + r[2, 1]) / s
        z = 0.25 * s
    if w < 0.0:
        x, y, z = -x, -y, -z
    err = np.empty(6)
    err[0] = goal_pos[0] - ee_pos[0]
    err[1] = goal_pos[1] - ee_pos[1]
    err[2] = goal_pos[2] - ee_pos[2]
    err[3] = 2.0 * x
    err[4] = 2.0 * y
    err[5] = 2.0 * z
    # task acceleration a = M_d^-1 (K_P xt - K_D xdot - h) - Jdot qd
    acc = np.empty(6)
    for i in range(6):
        xdot = 0.0
        jdq = 0.0
        for k in range(n):
            xdot += jac[i, k] * qvel[k]
            jdq += jacdot[i, k] * qvel[k]
        acc[i] = (kp[i] * err[i] - kd[i] * xdot - wrench[i]) / md[i] - jdq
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
    yq = np.empty(n)
    for k in range(n):
        v = zq[k]
        for i in range(6):
            v += jac[i, k] * rhs[i]
        yq[k] = v
    ratio = 0.0
    for k in range(n):
        v = bias[k] - passive[k]
        for j in range(n):
            v += mass[k, j] * yq[j]
        for i in range(6):
            v += jac[i, k] * wrench[i]
        lim = tau_limit[k]
        if v > lim:
            v_sat = lim
        elif v < -lim:
            v_sat = -lim
        else:
            v_sat = v
        rk = abs(v) / lim
        if rk > ratio:
            ratio = rk
        tau_out[k] = v_sat
    return ratio


class ImpedanceController:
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
        self._jac = np.zeros((6, nv))
        self._jacdot = np.zeros((6, nv))
        self._mass = np.zeros((nv, nv))
        self.tau = np.zeros(N_ARM)  # last saturated command
        self.max_torque_ratio = 0.0  # last max |tau_i| / limit_i before saturation
        self._bound: mujoco.MjData | None = None

    def __getstate__(self):
        # cached views would be copied as detached arrays: drop them, the copy rebinds on first use
        state = self.__dict__.copy()
        state["_bound"] = None
        state.pop("_views", None)
        return state

    def bind(self, data: mujoco.MjData) -> None:
        """Cache numpy views into ``data`` (each MjData attribute access costs ~0.3 us on the hot path)."""
        site = self.arm.ee_site
        self._bound = data
        self._views = (data.site_xpos[site], data.site_xmat[site], data.qpos, data.qvel,
                       data.qfrc_bias, data.qfrc_passive)

    # -- the hot path -----------------------------------------------------------------------------
    def torque(self, data: mujoco.MjData, goal_pos: np.ndarray, goal_mat: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """Saturated torques (7,) for goal position (3,), goal rotation matrix (9,) and measured h_e (6,)."""
        if data is not self._bound:
            self.bind(data)
        m, site = self.model, self.arm.ee_site
        ee_pos, ee_mat, qpos, qvel, bias, passive = self._views
        mujoco.mj_jacSite(m, data, self._jac[:3], self._jac[3:], site)
        mujoco.mj_jacDot(m, data, self._jacdot[:3], self._jacdot[3:], ee_pos, m.site_bodyid[site])
        mujoco.mj_fullM(m, data, self._mass)
        if self.backend == "numba":
            g = self.gains
            self.max_torque_ratio = _impedance_kernel(
                ee_pos, ee_mat, self._jac, self._jacdot, qpos, qvel,
                self._mass, bias, passive, goal_pos, goal_mat, wrench,
                g.kp, g.kd, g.md, self.posture, self.posture_stiffness, self.null_damping,
                self.pinv_damping2, self.torque_limits, self.tau,
            )  # fmt: skip
            return self.tau
        return self._torque_numpy(data, goal_pos, goal_mat, wrench)

    # -- readable reference implementation -------------------------------------------------------
    def _torque_numpy(self, data, goal_pos, goal_mat, wrench) -> np.ndarray:
        g, site = self.gains, self.arm.ee_site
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
