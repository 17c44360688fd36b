"""The part of the observation every task shares (layout :data:`OBS`), and its compiled filler.

Tasks append their own part after :data:`N_COMMON_OBS` (each task module's ``<TASK>_OBS`` table).
"""

from __future__ import annotations

from impedance_gym.jit import njit
from impedance_gym.se3_scalar import quat_conj, quat_from_mat9, quat_mul, quat_to_rotvec

OBS = {
    "qpos": slice(0, 7),
    "qvel": slice(7, 14),
    "hand_pos": slice(14, 17),
    "hand_quat": slice(17, 21),
    "hand_linvel": slice(21, 24),
    "hand_angvel": slice(24, 27),
    "goal_rel_pos": slice(27, 30),
    "goal_rel_rot": slice(30, 33),
    "wrench": slice(33, 39),
}
N_COMMON_OBS = 39

# Docstring rows of the shared part (filled into each env's docstring: one source for the layout).
SHARED_OBSERVATION_ROWS = (
    "| 0-6 | joint positions s0, s1, e0, e1, w0, w1, w2 | rad |",
    "| 7-13 | joint velocities | rad/s |",
    "| 14-16 | hand (probe tip) position | m, world |",
    "| 17-20 | hand orientation quaternion (w, x, y, z) | world |",
    "| 21-23 | hand linear velocity | m/s, world |",
    "| 24-26 | hand angular velocity | rad/s, world |",
    "| 27-29 | x_d position relative to the hand | m, hand frame |",
    "| 30-32 | x_d orientation relative to the hand (rotation vector) | rad, hand frame |",
    "| 33-38 | measured wrench h_e (force, moment about the probe tip) the hand exerts | N, N m, world |",
)


@njit(cache=True)
def common_observation(obs, arm_qpos, arm_qvel, hand_pos, hand_mat, twist, goal_pos, goal_mat, wrench):
    """Fill obs[0:39] (layout :data:`OBS`); twist is MuJoCo's (angular, linear)."""
    for k in range(7):
        obs[k] = arm_qpos[k]
        obs[7 + k] = arm_qvel[k]
    hand_quat = quat_from_mat9(hand_mat)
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
    relative = quat_to_rotvec(quat_mul(quat_conj(hand_quat), quat_from_mat9(goal_mat)))
    for k in range(3):
        obs[30 + k] = relative[k]
    for k in range(6):
        obs[33 + k] = wrench[k]
