"""The compiled scalar twin of :mod:`impedance_gym.se3`: the few rotation operations the hot path needs.

:mod:`impedance_gym.se3` is the readable, validated reference; these functions do the few operations the
per-step code needs with plain scalar arithmetic, so numba compiles them (and the kernels that call them:
the goal update and observation in :mod:`impedance_gym.stepmath`, the impedance law in
:mod:`impedance_gym.controller`). Without numba they run as ordinary Python. Quaternions are (w, x, y, z)
with w >= 0 where a sign is chosen; matrices are row-major 9-vectors. ``tests/test_se3_scalar.py`` checks
them against se3.
"""

from __future__ import annotations

import math

import numpy as np

from impedance_gym.jit import njit


@njit(cache=True)
def quat_from_mat9(m: np.ndarray) -> np.ndarray:
    """Shepperd's method on a row-major 3x3 (9,) rotation; returns w >= 0."""
    tr = m[0] + m[4] + m[8]
    q = np.empty(4)
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q[0] = 0.25 * s
        q[1] = (m[7] - m[5]) / s
        q[2] = (m[2] - m[6]) / s
        q[3] = (m[3] - m[1]) / s
    elif m[0] > m[4] and m[0] > m[8]:
        s = 2.0 * math.sqrt(1.0 + m[0] - m[4] - m[8])
        q[0] = (m[7] - m[5]) / s
        q[1] = 0.25 * s
        q[2] = (m[1] + m[3]) / s
        q[3] = (m[2] + m[6]) / s
    elif m[4] > m[8]:
        s = 2.0 * math.sqrt(1.0 + m[4] - m[0] - m[8])
        q[0] = (m[2] - m[6]) / s
        q[1] = (m[1] + m[3]) / s
        q[2] = 0.25 * s
        q[3] = (m[5] + m[7]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[8] - m[0] - m[4])
        q[0] = (m[3] - m[1]) / s
        q[1] = (m[2] + m[6]) / s
        q[2] = (m[5] + m[7]) / s
        q[3] = 0.25 * s
    if q[0] < 0.0:
        q *= -1.0
    return q


@njit(cache=True)
def mat9_from_quat(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Row-major rotation matrix of a unit quaternion, written into ``out`` (9,)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0] = 1.0 - 2.0 * (y * y + z * z)
    out[1] = 2.0 * (x * y - w * z)
    out[2] = 2.0 * (x * z + w * y)
    out[3] = 2.0 * (x * y + w * z)
    out[4] = 1.0 - 2.0 * (x * x + z * z)
    out[5] = 2.0 * (y * z - w * x)
    out[6] = 2.0 * (x * z - w * y)
    out[7] = 2.0 * (y * z + w * x)
    out[8] = 1.0 - 2.0 * (x * x + y * y)
    return out


@njit(cache=True)
def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    q[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    q[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    q[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    q[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    return q


@njit(cache=True)
def quat_conj(q: np.ndarray) -> np.ndarray:
    c = np.empty(4)
    c[0] = q[0]
    c[1] = -q[1]
    c[2] = -q[2]
    c[3] = -q[3]
    return c


@njit(cache=True)
def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion; q and -q agree."""
    sign = -1.0 if q[0] < 0.0 else 1.0
    w, x, y, z = sign * q[0], sign * q[1], sign * q[2], sign * q[3]
    s = math.sqrt(x * x + y * y + z * z)
    v = np.empty(3)
    scale = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, w) / s
    v[0] = x * scale
    v[1] = y * scale
    v[2] = z * scale
    return v


@njit(cache=True)
def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    angle = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    q = np.empty(4)
    if angle < 1e-12:
        q[0] = 1.0
        q[1] = 0.5 * v[0]
        q[2] = 0.5 * v[1]
        q[3] = 0.5 * v[2]
        return q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    s = math.sin(0.5 * angle) / angle
    q[0] = math.cos(0.5 * angle)
    q[1] = v[0] * s
    q[2] = v[1] * s
    q[3] = v[2] * s
    return q


@njit(cache=True)
def clamp_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """``v`` scaled down to norm ``limit`` if it is longer (direction kept)."""
    n = math.sqrt(np.sum(v * v))
    return v * (limit / n) if n > limit else v.copy()
