"""Per-env-step math of InteractionEnv in two compiled calls: the goal update and the shared observation.

At 50 Hz with 20 physics steps per env step, numpy-level Python here (dozens of ~1 us calls) costs as
much as the physics. Both functions are plain scalar code compiled by numba when it is installed and
ordinary Python otherwise (same results either way).
"""

from __future__ import annotations

import math

import numpy as np

from impedance_gym.jit import njit
from impedance_gym.rotations import (
    clamp_norm,
    mat_to_quat,
    quat_conj,
    quat_mul,
    quat_to_mat,
    quat_to_rotvec,
    rotvec_to_quat,
)

GOAL_DELTA, GOAL_ABSOLUTE = 0, 1


@njit(cache=True)
def update_goal(
    mode, action, goal_pos, goal_mat, hand_pos, hand_mat, low, high, nominal_quat,
    max_step, max_rotation_step, max_offset, max_angle, absolute_angle,
):  # fmt: skip
    """Apply an action to x_d in place (goal_pos (3,), goal_mat (9,)), then bound it around the hand.

    ``mode`` GOAL_DELTA: ``a[:3] * max_step`` added to the position, ``a[3:6] * max_rotation_step`` a
    world-frame rotation vector applied to the orientation. GOAL_ABSOLUTE: ``a[:3]`` in [-1, 1] mapped onto
    the box [low, high], ``a[3:6] * absolute_angle`` a world-frame rotation vector applied to ``nominal_quat``.
    """
    target = np.empty(3)
    rotation = np.empty(3)
    if mode == GOAL_ABSOLUTE:
        for k in range(3):
            target[k] = low[k] + 0.5 * (action[k] + 1.0) * (high[k] - low[k])
            rotation[k] = absolute_angle * action[3 + k]
        quat = quat_mul(rotvec_to_quat(rotation), nominal_quat)
    else:
        for k in range(3):
            target[k] = goal_pos[k] + max_step * action[k]
            rotation[k] = max_rotation_step * action[3 + k]
        quat = quat_mul(rotvec_to_quat(rotation), mat_to_quat(goal_mat))
    set_goal(target, quat, goal_pos, goal_mat, hand_pos, hand_mat, low, high, max_offset, max_angle)


@njit(cache=True)
def set_goal(target, quat, goal_pos, goal_mat, hand_pos, hand_mat, low, high, max_offset, max_angle):
    """x_d = (target, quat), kept within ``max_offset`` m / ``max_angle`` rad of the hand and inside the box."""
    offset = clamp_norm(target - hand_pos, max_offset)
    for k in range(3):
        goal_pos[k] = min(max(hand_pos[k] + offset[k], low[k]), high[k])
    hand_quat = mat_to_quat(hand_mat)
    relative = clamp_norm(quat_to_rotvec(quat_mul(quat, quat_conj(hand_quat))), max_angle)  # world frame
    quat_to_mat(quat_mul(rotvec_to_quat(relative), hand_quat), goal_mat)


@njit(cache=True)
def common_observation(obs, arm_qpos, arm_qvel, hand_pos, hand_mat, twist, goal_pos, goal_mat, wrench):
    """Fill obs[0:39] (layout ``impedance_gym.env.OBS``); twist is MuJoCo's (angular, linear)."""
    for k in range(7):
        obs[k] = arm_qpos[k]
        obs[7 + k] = arm_qvel[k]
    hand_quat = mat_to_quat(hand_mat)
    for k in range(3):
        obs[14 + k] = hand_pos[k]
        obs[21 + k] = twist[3 + k]
        obs[24 + k] = twist[k]
    for k in range(4):
        obs[17 + k] = hand_quat[k]
    # x_d relative to the hand, in the hand frame: R^T (p_d - p), and log(R^T R_d)
    for k in range(3):
        obs[27 + k] = (hand_mat[k] * (goal_pos[0] - hand_pos[0]) + hand_mat[3 + k] * (goal_pos[1] - hand_pos[1])
                       + hand_mat[6 + k] * (goal_pos[2] - hand_pos[2]))
    relative = quat_to_rotvec(quat_mul(quat_conj(hand_quat), mat_to_quat(goal_mat)))
    for k in range(3):
        obs[30 + k] = relative[k]
    for k in range(6):
        obs[33 + k] = wrench[k]


@njit(cache=True)
def clip_finite(action, low, high, out) -> bool:
    """out = clip(action, low, high); False (out undefined) if any entry is NaN or infinite."""
    for k in range(action.shape[0]):
        a = action[k]
        if not math.isfinite(a):
            return False
        out[k] = min(max(a, low[k]), high[k])
    return True
