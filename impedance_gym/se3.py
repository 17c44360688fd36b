"""Rigid-body math for task-space impedance control: SO(3), SE(3), quaternions, dual quaternions, ScLERP.

Pure numpy; nothing here knows about MuJoCo. The formulas follow chapter 2 and section 3.2 of the thesis
the package is built on (Rodrigues, ZYX Euler angles eq. 2.3-2.6, dual quaternions, power of a unit dual
quaternion section 2.6.4, ScLERP Algorithm 1, adjoint section 2.8, analytic Jacobian).

Conventions, used by every function in this module:

* SI units: metres, radians, seconds.
* Quaternions are float arrays of shape (4,) ordered (w, x, y, z), scalar first (MuJoCo's order too).
  q and -q are the same rotation. Wherever a sign is chosen (quat_from_matrix, logs, quat_error, dq_power)
  it is the one with w >= 0 (rotation angle <= pi); for an exact half turn (w == 0) the first non-zero
  vector component is made positive, so the choice never depends on the sign of the input.
* A rotation matrix R maps body-frame coordinates to world-frame coordinates.
* Poses are 4x4 homogeneous matrices T = [[R, p], [0, 1]]: the body frame's orientation and origin in the
  world frame.
* Every 6-vector (twist, Jacobian row block, velocity) is ordered (v, omega): linear part first, angular part
  last, as the thesis twist of section 2.8. se3_exp, se3_log, adjoint and analytic_jacobian_map all use it.
* Rotation vectors (exponential coordinates of SO(3)) are omega = theta * u; logs return theta in [0, pi].
* ZYX Euler angles are phi = (phi_z, phi_y, phi_x), R = Rz(phi_z) @ Ry(phi_y) @ Rx(phi_x) (thesis eq. 2.3).
* Unit dual quaternions are float arrays of shape (8,), real part first: [q_r (4), q_d (4)] with
  q_d = 1/2 p (x) q_r, p the translation as a pure quaternion (thesis section 2.6.3).
  dq_mul(a, b) corresponds to T_a @ T_b, and dq_conj to the inverse transform.

Shape checks raise ValueError. The per-step helpers quat_mul and quat_error skip validation on purpose: the
impedance law calls them inside the physics loop.
"""

from __future__ import annotations

import math
import operator

import numpy as np
import numpy.typing as npt

__all__ = [
    "GimbalLockError",
    "adjoint",
    "aligned_rotation",
    "analytic_jacobian_map",
    "analytic_jacobian_map_dot",
    "dq_conj",
    "dq_from_transform",
    "dq_mul",
    "dq_normalize",
    "dq_power",
    "dq_screw_parameters",
    "dq_to_transform",
    "euler_zyx_from_matrix",
    "euler_zyx_rate_matrix",
    "euler_zyx_rate_matrix_inv",
    "euler_zyx_rate_matrix_inv_dot",
    "make_transform",
    "matrix_from_euler_zyx",
    "quat_conj",
    "quat_error",
    "quat_from_axis_angle",
    "quat_from_matrix",
    "quat_mul",
    "quat_normalize",
    "quat_to_axis_angle",
    "quat_to_matrix",
    "sclerp",
    "sclerp_path",
    "se3_exp",
    "se3_log",
    "skew",
    "so3_exp",
    "so3_log",
    "transform_inv",
]

FloatArray = npt.NDArray[np.float64]

# Below this rotation angle the closed forms sin(t)/t, (1 - cos t)/t^2, ... cancel catastrophically; their
# Taylor series (truncated after the t^4 term, remainder < 1e-16 here) are used instead.
_SERIES_ANGLE = 1e-2
# |cos(phi_y)| below this is treated as gimbal lock: E(phi) is singular and E^-1 would be ~1/0.
_GIMBAL_TOL = 1e-9
# Float slop accepted on the ScLERP parameter, e.g. from tau = k / (n - 1) arithmetic.
_TAU_SLOP = 1e-12

_I3 = np.eye(3)


def _flip_sign(w: float, x: float, y: float, z: float) -> bool:
    """True if (w, x, y, z) must be negated to be the canonical representative (see module docstring)."""
    # Tuple comparison: -0.0 == 0.0, so it looks at the first non-zero component.
    return w < 0.0 or (w == 0.0 and (x, y, z) < (0.0, 0.0, 0.0))


class GimbalLockError(ValueError):
    """ZYX Euler-angle rates are undefined because cos(phi_y) = 0 (phi_y = +-pi/2)."""


# --------------------------------------------------------------------------------------------------
# validation helpers (cheap shape checks, so that a wrong shape fails here and not deep inside a product)


def _vec(x: npt.ArrayLike, n: int, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    return a


def _mat(x: npt.ArrayLike, n: int, name: str) -> FloatArray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n, n):
        raise ValueError(f"{name} must have shape ({n}, {n}), got {a.shape}")
    return a


# --------------------------------------------------------------------------------------------------
# quaternions


def skew(v: npt.ArrayLike) -> FloatArray:
    """Hat operator: the 3x3 skew-symmetric matrix with skew(v) @ w == cross(v, w) (thesis section 2.1.2)."""
    x, y, z = _vec(v, 3, "v")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_mul(q: npt.ArrayLike, p: npt.ArrayLike) -> FloatArray:
    """Hamilton product q (x) p of (w, x, y, z) quaternions: (q0 p0 - q.p, q0 p + p0 q + q x p).

    R(q (x) p) = R(q) @ R(p). No validation: this is called in the control loop.
    """
    # tolist(): arithmetic on Python floats is ~3x faster than on numpy scalars for 4-element inputs
    w1, x1, y1, z1 = np.asarray(q, dtype=np.float64).tolist()
    w2, x2, y2, z2 = np.asarray(p, dtype=np.float64).tolist()
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_conj(q: npt.ArrayLike) -> FloatArray:
    """Conjugate (w, -x, -y, -z); for a unit quaternion this is the inverse rotation."""
    w, x, y, z = _vec(q, 4, "q")
    return np.array([w, -x, -y, -z])


def quat_normalize(q: npt.ArrayLike) -> FloatArray:
    """q / |q|. Raises ValueError for a (near) zero quaternion, which has no rotation to preserve."""
    a = _vec(q, 4, "q")
    n = float(np.linalg.norm(a))
    if not n > 1e-12:
        raise ValueError(f"cannot normalize quaternion with norm {n}")
    return a / n


def quat_from_matrix(R: npt.ArrayLike) -> FloatArray:
    """Unit quaternion (w >= 0) of a rotation matrix, by Shepperd's method.

    The naive w = sqrt(1 + tr R) / 2 loses all precision near 180 degrees (w -> 0). Shepperd's method takes
    the square root of whichever of 4w^2, 4x^2, 4y^2, 4z^2 is largest (the largest is >= 1/4 of their sum 4,
    so never tiny) and gets the other three components from off-diagonal sums/differences divided by it.
    """
    m = _mat(R, 3, "R")
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    k = int(np.argmax([tr, m[0, 0], m[1, 1], m[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))  # s = 4w
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))  # s = 4x
        q = np.array([(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s])
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))  # s = 4y
        q = np.array([(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))  # s = 4z
        q = np.array([(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s])
    if _flip_sign(*q):  # canonical sign, so callers can rely on the rotation angle being <= pi
        q = -q
    return q / np.linalg.norm(q)  # absorbs the error of a slightly non-orthonormal input


def quat_to_matrix(q: npt.ArrayLike) -> FloatArray:
    """Rotation matrix of a quaternion. Scaled by 2/|q|^2 so a non-unit q still gives a proper rotation."""
    w, x, y, z = _vec(q, 4, "q")
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return np.array(
        [
            [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
            [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
            [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
        ]
    )


def quat_from_axis_angle(axis: npt.ArrayLike, angle: float) -> FloatArray:
    """(cos(angle/2), u sin(angle/2)) with u = axis/|axis| (thesis section 2.3.2); any real angle."""
    a = _vec(axis, 3, "axis")
    n = float(np.linalg.norm(a))
    if not n > 1e-12:
        raise ValueError(f"rotation axis must be non-zero, got norm {n}")
    half = 0.5 * float(angle)
    return np.concatenate(([math.cos(half)], (math.sin(half) / n) * a))


def quat_to_axis_angle(q: npt.ArrayLike) -> tuple[FloatArray, float]:
    """(unit axis, angle), angle in [0, pi]: the sign of q is chosen so that w >= 0 (shortest rotation).

    atan2(|vec|, w) instead of the thesis's 2 arccos(q0) keeps full precision near 0 and near pi. For a zero
    rotation the axis is undefined; (1, 0, 0) is returned then.
    """
    a = quat_normalize(q)
    if _flip_sign(*a):
        a = -a
    n = float(np.linalg.norm(a[1:]))
    angle = 2.0 * math.atan2(n, a[0])
    if n < 1e-15:
        return np.array([1.0, 0.0, 0.0]), angle
    return a[1:] / n, angle


def quat_error(q_desired: npt.ArrayLike, q_current: npt.ArrayLike) -> FloatArray:
    """Orientation error of the impedance law, a world-frame 3-vector: 2 * vec(q_d (x) q_e*).

    With q_d = (eta_d, eps_d), q_e = (eta_e, eps_e) the vector part is Siciliano's
    eta_e eps_d - eta_d eps_e - S(eps_d) eps_e. q_d (x) q_e* is the rotation R_d R_e^T taking the current
    orientation to the desired one, expressed in the world frame, so the error equals 2 sin(theta/2) u for
    that rotation's axis u and angle theta: about theta * u for small angles, which makes the orientation
    stiffness K_P per radian. Its sign is chosen so that the scalar part eta_d eta_e + eps_d . eps_e is >= 0
    (theta <= pi, shortest rotation), so q and -q for either argument give the same error. The magnitude
    saturates at 2 for theta = pi, where both directions are equally short (tie broken as in the module
    docstring, so still independent of the signs of q_d and q_e).

    Both arguments must be unit quaternions; nothing is validated (called every physics step).
    """
    wd, xd, yd, zd = np.asarray(q_desired, dtype=np.float64).tolist()  # Python floats: faster, see quat_mul
    we, xe, ye, ze = np.asarray(q_current, dtype=np.float64).tolist()
    eta = wd * we + xd * xe + yd * ye + zd * ze
    ex = we * xd - wd * xe - (yd * ze - zd * ye)
    ey = we * yd - wd * ye - (zd * xe - xd * ze)
    ez = we * zd - wd * ze - (xd * ye - yd * xe)
    # eta == 0 is an exact half turn: both directions are equally short, take the one independent of signs
    k = 2.0 if eta > 0.0 or (eta == 0.0 and (ex, ey, ez) > (0.0, 0.0, 0.0)) else -2.0
    return np.array([k * ex, k * ey, k * ez])


# --------------------------------------------------------------------------------------------------
# ZYX Euler angles and the analytic Jacobian


def matrix_from_euler_zyx(phi: npt.ArrayLike) -> FloatArray:
    """R = Rz(phi_z) Ry(phi_y) Rx(phi_x) for phi = (phi_z, phi_y, phi_x), thesis eq. 2.3."""
    pz, py, px = _vec(phi, 3, "phi")
    cz, sz = math.cos(pz), math.sin(pz)
    cy, sy = math.cos(py), math.sin(py)
    cx, sx = math.cos(px), math.sin(px)
    return np.array(
        [
            [cy * cz, cz * sx * sy - cx * sz, sx * sz + cx * cz * sy],
            [cy * sz, cx * cz + sx * sy * sz, cx * sy * sz - cz * sx],
            [-sy, cy * sx, cx * cy],
        ]
    )


def euler_zyx_from_matrix(R: npt.ArrayLike) -> FloatArray:
    """(phi_z, phi_y, phi_x) of R, thesis eq. 2.4; phi_y in [-pi/2, pi/2], phi_z and phi_x in (-pi, pi].

    At gimbal lock (phi_y = +-pi/2) only phi_z -+ phi_x is determined; the split returned there is arbitrary.
    """
    m = _mat(R, 3, "R")
    return np.array(
        [
            math.atan2(m[1, 0], m[0, 0]),
            math.atan2(-m[2, 0], math.hypot(m[2, 1], m[2, 2])),
            math.atan2(m[2, 1], m[2, 2]),
        ]
    )


def euler_zyx_rate_matrix(phi: npt.ArrayLike) -> FloatArray:
    """E(phi) of thesis eq. 2.5 with world-frame omega = E(phi) @ phi_dot.

    Its columns are the world-frame axes of the three elementary rotations: z, Rz y, Rz Ry x.
    """
    pz, py, _ = _vec(phi, 3, "phi")
    cz, sz = math.cos(pz), math.sin(pz)
    cy, sy = math.cos(py), math.sin(py)
    return np.array([[0.0, -sz, cy * cz], [0.0, cz, cy * sz], [1.0, 0.0, -sy]])


def _cos_phi_y(py: float) -> float:
    cy = math.cos(py)
    if abs(cy) < _GIMBAL_TOL:
        raise GimbalLockError(f"ZYX Euler rates are singular at phi_y = {py} (cos(phi_y) = {cy})")
    return cy


def euler_zyx_rate_matrix_inv(phi: npt.ArrayLike) -> FloatArray:
    """E(phi)^-1 of thesis eq. 2.6 (J_r there): phi_dot = E^-1 @ omega.

    Raises GimbalLockError (a ValueError) when |cos(phi_y)| < 1e-9, where E is singular.
    """
    pz, py, _ = _vec(phi, 3, "phi")
    cy = _cos_phi_y(py)
    cz, sz = math.cos(pz), math.sin(pz)
    ty = math.sin(py) / cy
    return np.array([[cz * ty, sz * ty, 1.0], [-sz, cz, 0.0], [cz / cy, sz / cy, 0.0]])


def euler_zyx_rate_matrix_inv_dot(phi: npt.ArrayLike, phi_dot: npt.ArrayLike) -> FloatArray:
    """d/dt E(phi(t))^-1 for the Euler rates phi_dot, entry-wise derivative of eq. 2.6 (needed for dJ_A/dt).

    Raises GimbalLockError at cos(phi_y) = 0 like euler_zyx_rate_matrix_inv.
    """
    pz, py, _ = _vec(phi, 3, "phi")
    dz, dy, _ = _vec(phi_dot, 3, "phi_dot")
    cy = _cos_phi_y(py)
    cz, sz = math.cos(pz), math.sin(pz)
    sy = math.sin(py)
    ty = sy / cy
    sec2 = 1.0 / (cy * cy)  # d tan(phi_y) / d phi_y
    sec_tan = sy / (cy * cy)  # d sec(phi_y) / d phi_y
    return np.array(
        [
            [-sz * dz * ty + cz * dy * sec2, cz * dz * ty + sz * dy * sec2, 0.0],
            [-cz * dz, -sz * dz, 0.0],
            [-sz * dz / cy + cz * dy * sec_tan, cz * dz / cy + sz * dy * sec_tan, 0.0],
        ]
    )


def analytic_jacobian_map(phi: npt.ArrayLike) -> FloatArray:
    """A_bar = blockdiag(I3, E(phi)^-1), so that J_A = A_bar @ J maps q_dot to (p_dot, phi_dot).

    J is the geometric Jacobian with rows (linear velocity of the end-effector point, angular velocity), both
    in the world frame. The thesis (section 3.2) starts from the spatial Jacobian, whose linear part is the
    velocity of the body point at the world origin, and needs A = [[I, -p_hat], [0, I]] to move it to the
    end-effector point; with the point velocity as the linear part that -p_hat term is already applied, so
    it is omitted here.
    Raises GimbalLockError at cos(phi_y) = 0.
    """
    a = np.eye(6)
    a[3:, 3:] = euler_zyx_rate_matrix_inv(phi)
    return a


def analytic_jacobian_map_dot(phi: npt.ArrayLike, phi_dot: npt.ArrayLike) -> FloatArray:
    """d/dt A_bar = blockdiag(0, d/dt E^-1), for dJ_A/dt = dA_bar/dt @ J + A_bar @ dJ/dt."""
    a = np.zeros((6, 6))
    a[3:, 3:] = euler_zyx_rate_matrix_inv_dot(phi, phi_dot)
    return a


# --------------------------------------------------------------------------------------------------
# SO(3) and SE(3)


def _exp_coefficients(theta: float) -> tuple[float, float, float]:
    """(sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3), the Rodrigues / SE(3) left-Jacobian coefficients."""
    if theta < _SERIES_ANGLE:
        t2 = theta * theta
        return (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    s, c = math.sin(theta), math.cos(theta)
    return s / theta, (1.0 - c) / (theta * theta), (theta - s) / theta**3


def so3_exp(omega: npt.ArrayLike) -> FloatArray:
    """Rotation matrix of the rotation vector omega = theta u (Rodrigues, thesis section 2.1.2)."""
    w = _vec(omega, 3, "omega")
    a, b, _ = _exp_coefficients(float(np.linalg.norm(w)))
    W = skew(w)
    return _I3 + a * W + b * (W @ W)


def _rotvec_from_unit_quat(q: FloatArray) -> FloatArray:
    w, v = q[0], q[1:]
    if _flip_sign(*q):
        w, v = -w, -v
    n = float(np.linalg.norm(v))
    if n < 1e-8:
        # atan(x)/x = 1 - x^2/3 + ... with x = n/w < 1e-8, so 2/w is exact to rounding; avoids 0/0 at identity
        scale = 2.0 / w
    else:
        scale = 2.0 * math.atan2(n, w) / n
    return scale * v


def so3_log(R: npt.ArrayLike) -> FloatArray:
    """Rotation vector theta u of R with theta in [0, pi].

    Goes through the Shepperd quaternion instead of theta = arccos((tr R - 1)/2): arccos has infinite slope
    at both ends, so that formula loses precision for tiny angles and the axis is ill-conditioned near pi.
    At exactly pi either of the two opposite axes may be returned (both are correct).
    """
    return _rotvec_from_unit_quat(quat_from_matrix(R))


def make_transform(R: npt.ArrayLike, p: npt.ArrayLike) -> FloatArray:
    """4x4 homogeneous matrix [[R, p], [0, 1]]."""
    T = np.eye(4)
    T[:3, :3] = _mat(R, 3, "R")
    T[:3, 3] = _vec(p, 3, "p")
    return T


def transform_inv(T: npt.ArrayLike) -> FloatArray:
    """[[R^T, -R^T p], [0, 1]] (thesis section 2.1.3): exact for rigid transforms, cheaper than inv()."""
    m = _mat(T, 4, "T")
    Rt = m[:3, :3].T
    return make_transform(Rt, -Rt @ m[:3, 3])


def se3_exp(xi: npt.ArrayLike) -> FloatArray:
    """exp of the twist xi = (v, omega): [[exp(omega_hat), V v], [0, 1]], V = I + B W + C W^2.

    Same map as thesis eq. 2.1/2.2 (there written with a unit axis and angle theta) but in unscaled
    coordinates, so that omega = 0 (pure translation, eq. 2.2) needs no separate case.
    """
    x = _vec(xi, 6, "xi")
    v, w = x[:3], x[3:]
    a, b, c = _exp_coefficients(float(np.linalg.norm(w)))
    W = skew(w)
    W2 = W @ W
    return make_transform(_I3 + a * W + b * W2, (_I3 + b * W + c * W2) @ v)


def se3_log(T: npt.ArrayLike) -> FloatArray:
    """Twist xi = (v, omega) with se3_exp(xi) = T and |omega| in [0, pi].

    v = V^-1 p with V^-1 = I - W/2 + c W^2, c = (1 - (theta/2) cot(theta/2)) / theta^2, which is finite
    for all theta in [0, pi].
    """
    m = _mat(T, 4, "T")
    w = so3_log(m[:3, :3])
    theta = float(np.linalg.norm(w))
    if theta < _SERIES_ANGLE:
        t2 = theta * theta
        c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        half = 0.5 * theta
        c = (1.0 - half * math.cos(half) / math.sin(half)) / (theta * theta)
    W = skew(w)
    v = (_I3 - 0.5 * W + c * (W @ W)) @ m[:3, 3]
    return np.concatenate((v, w))


def adjoint(T: npt.ArrayLike) -> FloatArray:
    """Ad_T = [[R, p_hat R], [0, R]] for (v, omega) twists (thesis section 2.8).

    T se3_exp(xi) T^-1 = se3_exp(Ad_T xi), and adjoint(transform_inv(T)) = inv(adjoint(T)) (eq. 2.8).
    """
    m = _mat(T, 4, "T")
    R = m[:3, :3]
    a = np.zeros((6, 6))
    a[:3, :3] = R
    a[:3, 3:] = skew(m[:3, 3]) @ R
    a[3:, 3:] = R
    return a


# --------------------------------------------------------------------------------------------------
# dual quaternions


def dq_from_transform(T: npt.ArrayLike) -> FloatArray:
    """Unit dual quaternion [q_r, q_d] of T, q_d = 1/2 p (x) q_r (thesis section 2.6.3); q_r has w >= 0."""
    m = _mat(T, 4, "T")
    qr = quat_from_matrix(m[:3, :3])
    qd = 0.5 * quat_mul(np.concatenate(([0.0], m[:3, 3])), qr)
    return np.concatenate((qr, qd))


def dq_to_transform(dq: npt.ArrayLike) -> FloatArray:
    """4x4 matrix of a unit dual quaternion: R from q_r, p = 2 vec(q_d (x) q_r*).

    Dividing p by |q_r|^2 makes a uniformly scaled dual quaternion map to the same transform; dq and -dq
    map to the same transform.
    """
    a = _vec(dq, 8, "dq")
    qr, qd = a[:4], a[4:]
    p = 2.0 * quat_mul(qd, quat_conj(qr))[1:] / float(qr @ qr)
    return make_transform(quat_to_matrix(qr), p)


def dq_mul(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """(P + eps Q) (x) (U + eps V) = P U + eps (Q U + P V) (thesis section 2.6.1); matches T_a @ T_b."""
    x = _vec(a, 8, "a")
    y = _vec(b, 8, "b")
    return np.concatenate((quat_mul(x[:4], y[:4]), quat_mul(x[4:], y[:4]) + quat_mul(x[:4], y[4:])))


def dq_conj(dq: npt.ArrayLike) -> FloatArray:
    """P* + eps Q*, quaternion conjugate of both parts (thesis section 2.6.1).

    For a unit dual quaternion A, A (x) A* = 1, so this is the inverse transform.
    """
    a = _vec(dq, 8, "dq")
    return a * np.array([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])


def dq_normalize(dq: npt.ArrayLike) -> FloatArray:
    """Nearest unit dual quaternion: |q_r| = 1 and q_r . q_d = 0 (thesis section 2.6.2).

    Both parts are divided by |q_r| (the transform is unchanged by scaling), then the component of q_d along
    q_r is removed: it is the scalar part of 2 q_d (x) q_r*, which a translation (a pure quaternion) cannot
    have.
    """
    a = _vec(dq, 8, "dq")
    n = float(np.linalg.norm(a[:4]))
    if not n > 1e-12:
        raise ValueError(f"dual quaternion real part has norm {n}; it does not represent a rigid transform")
    qr, qd = a[:4] / n, a[4:] / n
    return np.concatenate((qr, qd - float(qr @ qd) * qr))


def _shortest(dq: FloatArray) -> FloatArray:
    # A and -A are the same transform; w >= 0 picks the screw with angle theta <= pi.
    return -dq if _flip_sign(*dq[:4]) else dq


def dq_screw_parameters(dq: npt.ArrayLike) -> tuple[float, float, FloatArray, FloatArray]:
    """Screw parameters (theta, d, u, m) of a unit dual quaternion, thesis section 2.6.4.

    theta in [0, pi] is the rotation angle (sign of dq chosen for the shortest screw), u the unit axis
    direction, d = p . u the translation along the axis, and m = 1/2 (p x u + (p - d u) cot(theta/2)) the
    moment of the axis line: m = c x u for any point c on the axis. For theta ~ 0 (pure translation, case 2)
    the axis is the translation direction: u = p / |p| (or (1, 0, 0) if p = 0), d = |p|, m = 0.
    """
    a = _shortest(dq_normalize(dq))
    qr, qd = a[:4], a[4:]
    p = 2.0 * quat_mul(qd, quat_conj(qr))[1:]
    sin_half = float(np.linalg.norm(qr[1:]))
    if sin_half < 1e-12:
        d = float(np.linalg.norm(p))
        u = p / d if d > 0.0 else np.array([1.0, 0.0, 0.0])
        return 0.0, d, u, np.zeros(3)
    theta = 2.0 * math.atan2(sin_half, qr[0])
    u = qr[1:] / sin_half
    d = float(p @ u)
    m = 0.5 * (np.cross(p, u) + (p - d * u) * (qr[0] / sin_half))
    return theta, d, u, m


def dq_power(dq: npt.ArrayLike, tau: float) -> FloatArray:
    """A^tau for a unit dual quaternion A and any real tau, via its screw (thesis section 2.6.4).

    The sign of A is first chosen so that the real part has w >= 0, i.e. the screw angle theta <= pi (shortest
    path); A^tau then rotates by tau * theta about the axis u while translating tau * d along it. The thesis's
    case 1 reads, with h = theta/2,
        A_r^tau = (cos(tau h), u sin(tau h)),
        A_d^tau = (-tau d/2 sin(tau h), m sin(tau h) + tau d/2 u cos(tau h)).
    Substituting u = v / sin(h) (v = vec(A_r)) and the thesis's m, and writing s = sin(tau h) / sin(h),
    gives the form evaluated here, with no 1/sin(h) and no cot(h):
        A_r^tau = (cos(tau h), s v),
        A_d^tau = (-tau/2 (p.v) s, s/2 (p x v) + s/2 cos(h) p + g/2 (p.v) v),
        g = (tau cos(tau h) - cos(h) s) / sin(h)^2.
    s and g are smooth in h; at h -> 0 (case 2, pure translation) s -> tau and g -> tau (1 - tau^2) / 3, and
    their series are used there, so tiny rotations blend continuously into pure translation.
    The input is normalized first (dq_normalize), which guards against drift in a product chain.
    """
    a = _shortest(dq_normalize(dq))
    t = float(tau)
    qr, qd = a[:4], a[4:]
    w, v = float(qr[0]), qr[1:]
    p = 2.0 * quat_mul(qd, quat_conj(qr))[1:]
    sin_half = float(np.linalg.norm(v))
    half = math.atan2(sin_half, w)  # theta / 2 in [0, pi/2]
    # sin(t h) / sin(h) through sinc, which is accurate at 0 and never divides by a small number (h <= pi/2).
    s = t * float(np.sinc(t * half / math.pi) / np.sinc(half / math.pi))
    if sin_half > 1e-4:
        g = (t * math.cos(t * half) - w * s) / (sin_half * sin_half)
    else:
        # leading term of the series; the O(h^2) remainder is multiplied by (p.v) v = O(h^2) below
        g = t * (1.0 - t * t) / 3.0
    pv = float(p @ v)
    pxv = np.cross(p, v)
    real = np.concatenate(([math.cos(t * half)], s * v))
    dual = np.concatenate(([-0.5 * t * pv * s], 0.5 * s * pxv + 0.5 * s * w * p + 0.5 * g * pv * v))
    return np.concatenate((real, dual))


# --------------------------------------------------------------------------------------------------
# screw linear interpolation


def _check_tau(tau: float) -> float:
    t = float(tau)
    if not (-_TAU_SLOP <= t <= 1.0 + _TAU_SLOP):  # also rejects NaN
        raise ValueError(f"ScLERP parameter tau must be in [0, 1], got {tau}")
    return min(max(t, 0.0), 1.0)


def _sclerp_factors(T0: npt.ArrayLike, T1: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    # A and the relative motion A* (x) B, i.e. T0^-1 T1 expressed in T0's frame.
    a = dq_from_transform(T0)
    return a, dq_mul(dq_conj(a), dq_from_transform(T1))


def sclerp(T0: npt.ArrayLike, T1: npt.ArrayLike, tau: float) -> FloatArray:
    """Screw linear interpolation between poses, thesis Algorithm 1: C(tau) = A (x) (A* (x) B)^tau.

    A, B are the unit dual quaternions of T0, T1 (4x4 matrices); returns the 4x4 pose C(tau), with
    C(0) = T0 and C(1) = T1. The path is a single constant screw motion (rotation about and translation
    along one fixed axis), equal to T0 se3_exp(tau se3_log(T0^-1 T1)). dq_power picks the shortest screw
    (angle <= pi), so the result does not depend on the signs of the quaternions of T0 and T1. tau outside
    [0, 1] (beyond 1e-12 of float slop) raises ValueError.
    """
    t = _check_tau(tau)
    a, rel = _sclerp_factors(T0, T1)
    return dq_to_transform(dq_mul(a, dq_power(rel, t)))


def sclerp_path(T0: npt.ArrayLike, T1: npt.ArrayLike, n: int) -> FloatArray:
    """(n, 4, 4) array of ScLERP poses at tau = 0, 1/(n-1), ..., 1: n guiding poses, T0 to T1 inclusive.

    Consecutive poses differ by the same relative screw motion. n must be an integer >= 2 (else ValueError).
    """
    try:
        count = operator.index(n)
    except TypeError:
        raise ValueError(f"n must be an integer >= 2, got {n!r}") from None
    if count < 2:
        raise ValueError(f"n must be an integer >= 2, got {count}")
    a, rel = _sclerp_factors(T0, T1)
    taus = np.linspace(0.0, 1.0, count)
    return np.stack([dq_to_transform(dq_mul(a, dq_power(rel, float(t)))) for t in taus])


def aligned_rotation(rotation: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``rotation`` (3x3) turned the least so that its z axis lies along the unit ``axis``.

    Parallel axes need no turn; anti-parallel ones turn by pi about the rotation's own x axis (any axis
    normal to z would do; this one keeps the result deterministic instead of dividing by a zero cross).
    """
    z = rotation[:, 2]
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    cross = np.cross(z, axis)
    sin, cos = float(np.linalg.norm(cross)), float(z @ axis)
    angle = math.atan2(sin, cos)
    if angle < 1e-12:
        return rotation.copy()
    if sin < 1e-12:  # anti-parallel
        return so3_exp(rotation[:, 0] * math.pi) @ rotation
    return so3_exp(cross / sin * angle) @ rotation
