"""What an action means: the action modes, their scales, the forward map (action -> x_d) and its inverse.

The one home of the action semantics. :class:`ActionMap` builds the action space of an env, applies an
action to the desired pose x_d (:meth:`ActionMap.apply`, what ``env.step`` does) and turns a target x_d
back into an action (:meth:`ActionMap.encode`, what the scripted policies use), so the two directions
cannot drift apart. The per-step pieces (:func:`update_goal`, :func:`set_goal`, :func:`clip_finite`) are
plain scalar code compiled by numba when it is installed (about 1 us per numpy-level call would cost as
much as the physics at 50 Hz) and ordinary Python otherwise, with the same results.

Modes (every element in [-1, 1]; finite values outside are clipped, NaN/Inf refused):

* ``goal_delta`` (default, 6-D): ``a[:3] * MAX_GOAL_STEP`` m is added to the goal position and
  ``a[3:6] * MAX_GOAL_ROTATION_STEP`` rad is a world-frame rotation vector applied to the goal orientation.
* ``goal_absolute`` (6-D): ``a[:3]`` maps linearly onto the task box (world) and ``a[3:6] *
  GOAL_ABSOLUTE_ANGLE`` is a world-frame rotation vector applied to the task's nominal orientation.
* ``variable_impedance`` (12-D): ``a[:6]`` as in ``goal_delta``; ``a[6:12]`` scales K_P per axis
  log-uniformly in ``STIFFNESS_SCALE_RANGE`` (``4 ** a_i``), K_D following at the fixed damping ratio.
* grasping tasks append one grasp command, always last (> 0: close the hand, <= 0: open it).

In every mode x_d is then kept within ``max_goal_offset`` m (default ``MAX_GOAL_OFFSET``) and
``max_goal_angle`` rad (default ``MAX_GOAL_ANGLE``) of the hand and inside the task box. The clamp caps what
the moving goal can push: at most K_P * max_goal_offset (150 N/m * 0.10 m = 15 N) and K_P,rot *
max_goal_angle (75 N m) -- the method's claim "whatever the stiffness" ends where the environment needs more.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from impedance_gym import se3
from impedance_gym.jit import njit
from impedance_gym.se3_scalar import (
    clamp_norm,
    mat9_from_quat,
    quat_conj,
    quat_from_mat9,
    quat_mul,
    quat_to_rotvec,
    rotvec_to_quat,
)

ACTION_MODES = ("goal_delta", "goal_absolute", "variable_impedance")
MAX_GOAL_STEP = 0.01  # m per env step at |action| = 1 (goal_delta)
MAX_GOAL_ROTATION_STEP = 0.05  # rad per env step at |action| = 1
MAX_GOAL_OFFSET = 0.10  # m: x_d is kept within this distance of the hand
MAX_GOAL_ANGLE = 0.5  # rad: and within this angle of the hand's orientation
GOAL_ABSOLUTE_ANGLE = math.pi  # goal_absolute: a[3:6] * pi is a rotation vector from the nominal orientation
STIFFNESS_SCALE_RANGE = (0.25, 4.0)  # variable_impedance: K_P scale per axis, log-uniform in the action
GOAL_DELTA, GOAL_ABSOLUTE = 0, 1


class ActionMap:
    """The action format of one env: its mode, task box, nominal orientation and grasp command."""

    def __init__(self, mode: str, box: tuple[np.ndarray, np.ndarray], nominal_rotation: np.ndarray,
                 has_grasp: bool, max_offset: float = MAX_GOAL_OFFSET,
                 max_angle: float = MAX_GOAL_ANGLE) -> None:  # fmt: skip
        if mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {mode!r}")
        self.mode = mode
        self.low = np.asarray(box[0], dtype=float)
        self.high = np.asarray(box[1], dtype=float)
        self.nominal_rotation = np.array(nominal_rotation, dtype=float)
        self.nominal_quat = quat_from_mat9(np.ascontiguousarray(self.nominal_rotation).reshape(9))
        self.has_grasp = bool(has_grasp)
        self.max_offset = float(max_offset)
        self.max_angle = float(max_angle)
        size = (12 if mode == "variable_impedance" else 6) + int(self.has_grasp)
        self.space = spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
        self._space_low = self.space.low.astype(np.float64)
        self._space_high = self.space.high.astype(np.float64)
        self._code = GOAL_ABSOLUTE if mode == "goal_absolute" else GOAL_DELTA

    # -- forward: action -> x_d -------------------------------------------------------------------
    def checked(self, action) -> np.ndarray:
        """The action as float64, clipped to the box; ValueError for a wrong shape or a NaN/Inf entry."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.space.shape:
            raise ValueError(f"action must have shape {self.space.shape}, got {action.shape}")
        clipped = np.empty_like(action)
        if not clip_finite(action, self._space_low, self._space_high, clipped):
            raise ValueError(f"action must be finite (no NaN/Inf), got {action}")
        return clipped

    def grasp_command(self, action: np.ndarray) -> float | None:
        return float(action[-1]) if self.has_grasp else None

    def stiffness_scale(self, action: np.ndarray) -> np.ndarray | None:
        """variable_impedance: the K_P scale per axis (``4 ** a_i``); None in the other modes."""
        if self.mode != "variable_impedance":
            return None
        lo, hi = STIFFNESS_SCALE_RANGE
        return np.exp(np.log(lo) + (action[6:12] + 1.0) * 0.5 * (np.log(hi) - np.log(lo)))

    def apply(self, action: np.ndarray, goal_pos: np.ndarray, goal_mat: np.ndarray, hand_pos: np.ndarray,
              hand_mat: np.ndarray) -> None:  # fmt: skip
        """Move x_d (goal_pos (3,), goal_mat (9,), in place) by a checked action, bounded around the hand."""
        update_goal(self._code, action, goal_pos, goal_mat, hand_pos, hand_mat, self.low, self.high,
                    self.nominal_quat, MAX_GOAL_STEP, MAX_GOAL_ROTATION_STEP, self.max_offset, self.max_angle,
                    GOAL_ABSOLUTE_ANGLE)  # fmt: skip

    def set_goal(self, pos, rotation, goal_pos: np.ndarray, goal_mat: np.ndarray, hand_pos: np.ndarray,
                 hand_mat: np.ndarray) -> None:  # fmt: skip
        """x_d = (pos, rotation 3x3), kept inside the task box and near the hand; ValueError if not finite."""
        pos = np.asarray(pos, dtype=float)
        rotation = np.ascontiguousarray(rotation, dtype=float)
        if pos.shape != (3,) or rotation.shape != (3, 3):
            raise ValueError(f"set_goal needs a position (3,) and a rotation (3, 3), got {pos.shape}, {rotation.shape}")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rotation))):
            raise ValueError("set_goal needs a finite position and rotation (no NaN/Inf)")
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ValueError("set_goal needs a rotation matrix (orthonormal, det +1)")
        set_goal(pos, quat_from_mat9(rotation.reshape(9)), goal_pos, goal_mat, hand_pos, hand_mat, self.low,
                 self.high, self.max_offset, self.max_angle)  # fmt: skip

    # -- inverse: target x_d -> action ------------------------------------------------------------
    def encode(self, goal_pos: np.ndarray, goal_rot: np.ndarray, step: np.ndarray, target_rot: np.ndarray,
               grasp_command: float | None = None) -> np.ndarray:  # fmt: skip
        """The action that moves the current x_d (goal_pos, goal_rot 3x3) by ``step`` (m) to ``target_rot``.

        In ``goal_delta`` (and ``variable_impedance``, at the fixed K_P) each part is scaled as a whole into
        the unit box, so a step beyond one action keeps its direction; in ``goal_absolute`` the action is the
        box coordinate of ``goal_pos + step`` and the rotation vector of ``target_rot`` from the nominal
        orientation. Grasping tasks get ``grasp_command`` (default -1: open) as the last element.
        """
        if self.mode == "goal_absolute":
            normalised = np.clip(2.0 * (goal_pos + step - self.low) / (self.high - self.low) - 1.0, -1.0, 1.0)
            relative = se3.so3_log(target_rot @ self.nominal_rotation.T)  # world frame, |.| <= pi
            action = np.concatenate([normalised, relative / GOAL_ABSOLUTE_ANGLE])
        else:
            dpos = step / MAX_GOAL_STEP
            drot = se3.so3_log(target_rot @ goal_rot.T) / MAX_GOAL_ROTATION_STEP  # world frame
            # keep the direction: scale each part as a whole into the unit box
            dpos /= max(1.0, float(np.abs(dpos).max()))
            drot /= max(1.0, float(np.abs(drot).max()))
            action = np.concatenate([dpos, drot])
            if self.mode == "variable_impedance":
                action = np.concatenate([action, np.zeros(6)])  # scale 4**0 = 1: the fixed K_P
        if self.has_grasp:
            action = np.concatenate([action, [-1.0 if grasp_command is None else grasp_command]])
        return np.clip(action, -1.0, 1.0).astype(np.float32)


@njit(cache=True)
def update_goal(
    mode, action, goal_pos, goal_mat, hand_pos, hand_mat, low, high, nominal_quat,
    max_step, max_rotation_step, max_offset, max_angle, absolute_angle,
):  # fmt: skip
    """Apply an action to x_d in place (goal_pos (3,), goal_mat (9,)), then bound it around the hand."""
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
        quat = quat_mul(rotvec_to_quat(rotation), quat_from_mat9(goal_mat))
    set_goal(target, quat, goal_pos, goal_mat, hand_pos, hand_mat, low, high, max_offset, max_angle)


@njit(cache=True)
def set_goal(target, quat, goal_pos, goal_mat, hand_pos, hand_mat, low, high, max_offset, max_angle):
    """x_d = (target, quat), kept within ``max_offset`` m / ``max_angle`` rad of the hand and inside the box."""
    offset = clamp_norm(target - hand_pos, max_offset)
    for k in range(3):
        goal_pos[k] = min(max(hand_pos[k] + offset[k], low[k]), high[k])
    hand_quat = quat_from_mat9(hand_mat)
    relative = clamp_norm(quat_to_rotvec(quat_mul(quat, quat_conj(hand_quat))), max_angle)  # world frame
    mat9_from_quat(quat_mul(rotvec_to_quat(relative), hand_quat), goal_mat)


@njit(cache=True)
def clip_finite(action, low, high, out) -> bool:
    """out = clip(action, low, high); False (out undefined) if any entry is NaN or infinite."""
    for k in range(action.shape[0]):
        a = action[k]
        if not math.isfinite(a):
            return False
        out[k] = min(max(a, low[k]), high[k])
    return True


def action_space_doc(box: tuple[np.ndarray, np.ndarray], has_grasp: bool, grasp_what: str = "the handle") -> str:
    """The ``## Action Space`` section of a task's docstring, from the task box and grasp (one source for all)."""
    n, n_vi = 6 + int(has_grasp), 12 + int(has_grasp)
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    box_text = ", ".join(f"{axis} in [{lo[k]:.2f}, {hi[k]:.2f}]" for k, axis in enumerate("xyz"))
    lines = [
        f"* ``goal_delta`` (default): ``Box(-1, 1, ({n},))``. ``a[:3] * {MAX_GOAL_STEP:g}`` m is added to the goal",
        f"  position, ``a[3:6] * {MAX_GOAL_ROTATION_STEP:g}`` rad is a world-frame rotation vector applied to the goal"
        " orientation.",
        f"* ``goal_absolute``: ``Box(-1, 1, ({n},))``: ``a[:3]`` maps linearly onto the goal position in the task box",
        f"  ``{box_text}`` (m, world) and ``pi a[3:6]`` is a world-frame rotation",
        "  vector (rad) applied to the ready hand orientation (pointing straight down).",
        f"* ``variable_impedance``: ``Box(-1, 1, ({n_vi},))``: ``a[:6]`` as in ``goal_delta``; ``a[6:12]`` scales",
        f"  K_P per axis by ``4 ** a_i`` ({STIFFNESS_SCALE_RANGE[0]:g}x ... {STIFFNESS_SCALE_RANGE[1]:g}x), K_D follows"
        " at the fixed damping ratio 0.92.",
    ]
    if has_grasp:
        lines.append(f"* the last element is the grasp command: > 0 close (grasp {grasp_what}), <= 0 open (release).")
    lines += [
        f"In every mode x_d is then kept within ``max_goal_offset`` ({MAX_GOAL_OFFSET:.2f} m) and ``max_goal_angle``",
        f"({MAX_GOAL_ANGLE:g} rad) of the hand and inside the task box. Finite actions outside the box are clipped",
        "to it; NaN/Inf raise ``ValueError`` (:mod:`impedance_gym.actions`).",
    ]
    return "\n".join(lines)
