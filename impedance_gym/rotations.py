"""Lean rotation helpers for the per-env-step path (MuJoCo's C ``mju_*`` routines plus scalar math).

:mod:`impedance_gym.se3` is the readable, validated, MuJoCo-free reference; these do the same few
operations at a fraction of the cost (a numpy-level call is ~1 us, the se3 versions make dozens) and
are tested against it in ``tests/test_rotations.py``. Quaternions are (w, x, y, z); matrices are
row-major 9-vectors or 3x3.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=float).reshape(9))
    return q


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mulQuat(q, a, b)
    return q


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion; q and -q agree."""
    w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.array([2.0 * x, 2.0 * y, 2.0 * z])
    scale = 2.0 * math.atan2(s, w) / s
    return np.array([x * scale, y * scale, z * scale])


def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        q = np.array([1.0, 0.5 * x, 0.5 * y, 0.5 * z])
        return q / math.sqrt(q @ q)
    s = math.sin(0.5 * angle) / angle
    return np.array([math.cos(0.5 * angle), x * s, y * s, z * s])


def clamp_rotvec(v: np.ndarray, max_angle: float) -> np.ndarray:
    angle = math.sqrt(float(v @ v))
    return v * (max_angle / angle) if angle > max_angle else v
