"""Wipe-v0: wipe a stroke across a compliant table top, holding the normal force in a band."""

from __future__ import annotations

import math
import numbers
from typing import Any

import mujoco
import numpy as np

from impedance_gym.registration import register_task
from impedance_gym.rewards import tolerance
from impedance_gym.tasks.base import Experiment, ProgressMetric, Task, sample
from impedance_gym.validation import check_nonnegative, check_range

TABLE_NOMINAL_POS = np.array([0.62, 0.0, 0.70])  # world: centre of the unloaded top face at zero height offset
SURFACE_NORMAL = np.array([0.0, 0.0, 1.0])  # world, out of the table
STROKE_DIRECTION = np.array([0.0, 1.0, 0.0])  # world: the stroke runs along +y
TASK_BOX = (np.array([0.40, -0.30, 0.55]), np.array([0.85, 0.30, 1.05]))  # goal positions, world (m)
STROKE_CORRIDOR = 0.02  # m: contact counts only with the tip within this distance of the stroke line
BIN_WIDTH = 0.001  # m: the stroke is tracked in 1 mm bins
SUCCESS_COVERAGE = 0.90  # success: >= 90 % of the stroke wiped with the force in the band
CONTACT_FORCE = 0.05  # N: below this the pad is not in contact
TOUCH_GAP = 0.001  # m: the tip within this distance above the deflected top face touches it
MAX_HEIGHT_OFFSET = 0.03  # m: largest allowed height_offset (half-width)
MAX_STROKE_LENGTH = 0.30  # m

# task part of the observation, after the shared part (impedance_gym.observations.OBS)
WIPE_OBS = {
    "start_rel_pos": slice(39, 42),
    "end_rel_pos": slice(42, 45),
    "normal_rel": slice(45, 48),
    "force_target": 48,
    "force_tolerance": 49,
    "coverage": 50,
    "progress": 51,
}


class WipeTask(Task):
    """Wipe a stroke across a table with a Baxter arm under fixed-stiffness impedance control.

    ## Description
    A 7-DOF Baxter arm (torque-controlled, peak torques 50/15 N m) stands in front of a table whose top is
    a compliant surface (a sponge-like mat, or a table top on springs). The hand's existing probe tip is
    the wiping pad (there is no separate pad geom: the 5 mm hemispherical tip of the probe, site ``ee``,
    touches the surface). The arm must wipe a stroke of ``stroke_length`` (0.20 m) along world +y across
    the table, centred at (0.62, 0.0), pressing with a normal force inside the band ``force_target ±
    force_tolerance`` (5 ± 1 N). Every physics step (1 ms) applies the task-space impedance law with
    K_P = 150, K_D = 22.5, M_d = 1 on all six axes (:mod:`impedance_gym.controller`); the policy moves
    the desired pose x_d and never changes the stiffness (except in the ``variable_impedance`` comparison
    mode).

    The unknown properties, sampled per reset and hidden from the observation: the table's height
    offset (``height_offset``, ± 1 cm about the nominal top z = 0.70 m; ``info["env_height_offset"]``)
    and the surface's contact stiffness k_s (``stiffness``, N/m; ``info["env_stiffness"]``).
    The surface is a plate on a vertical spring joint of stiffness k_s with a stiff probe contact
    (``assets/wipe.xml`` says why it is not a MuJoCo contact solref). At rest the hand's spring K_P and the
    surface's k_s act in series: a goal depth D below the unloaded surface gives the normal force
    ``F = K_P k_s / (K_P + k_s) * D``. A fixed goal depth therefore gives a force that depends on the
    unknown height and stiffness (too light on a soft or low table, too hard on a stiff or high one);
    a moving goal that senses the wrench can hold the band. The default band is 5 ± 1 N, narrower than
    the 5 ± 3 N first proposed: at K_P = 150 N/m the arm is the softer spring, ± 3 N is ± 2 cm of goal
    depth on a rigid table (twice the ± 1 cm height uncertainty), and a fixed depth would fail only on the
    softest surfaces. The plate also has a stiff shear give (3000 N/m in x and y) under the pad, without
    which static friction makes the contact a laterally rigid constraint and the pad chatters.

    ## Action Space
    {action space}

    ## Observation Space
    ``Box(-inf, inf, (52,), float64)``, all measured (noisy if ``joint_noise_std``/``ft_noise_std``):

    | index | content | unit / frame |
    |---|---|---|
    {shared observation rows}
    | 39-41 | stroke start on the NOMINAL table top (height offset 0) relative to the hand | m, hand frame |
    | 42-44 | stroke end on the nominal table top relative to the hand | m, hand frame |
    | 45-47 | surface normal (out of the table) | unit vector, hand frame |
    | 48 | force target (``force_target``) | N |
    | 49 | force tolerance (``force_tolerance``) | N |
    | 50 | stroke coverage: fraction of the stroke wiped so far with the force in the band | - |
    | 51 | stroke progress: the tip's position along the stroke / stroke length (0 start, 1 end) | - |

    ## Rewards
    ``dense`` (default): the shared potential-based form (``impedance_gym.env.InteractionEnv._dense_reward``),
    ``reward = (Phi_t - Phi_t-1) + 10 success - ctrl``, so the shaping telescopes over an episode.
    ``Phi = reach + force + 5 coverage`` with ``reach = tolerance(|tip - stroke start|, (0, 1 cm), margin
    0.2 m)`` until the first wiped bin (then 1), ``force = tolerance(|F_n - force_target|, (0,
    force_tolerance), margin 5 N)`` while the pad touches the surface (else 0) and ``coverage`` as in the
    observation; ``success`` = 1 on the success step; ``ctrl = 0.1 min(1, max(0, max_torque_ratio - 0.9))``.
    ``info["reward_shaping"]``, ``info["reward_success"]``, ``info["reward_ctrl"]`` hold the terms and
    ``info["reward_potential"]`` Phi. ``sparse``: 1 on the success step, else 0.
    {safety costs}

    ## Success (``info["is_success"]``)
    The stroke is tracked per env step in 1 mm bins: a bin counts as wiped when the tip passed over it
    (between the previous and the current env step, within 2 cm of the stroke line) while the pad was in
    contact with the true normal force ``F_n`` inside the band. ``F_n`` (``info["normal_force"]``, N)
    is the force the surface carries (its spring, damper and, when pressed 10 cm down, the rigid table
    under it): at rest it equals the probe-surface contact force (``info["contact_normal_force"]``),
    which is not used because the light plate's stiff contact chatters from one physics step to the next.
    The pad touches the surface when the tip is within 1 mm of the deflected top face and ``F_n > 0.05
    N``. Success: the wiped fraction (``info["stroke_coverage"]``) reaches 90 %. The episode terminates on
    success. ``info`` also reports ``in_contact``, ``force_in_band``, ``stroke_progress``,
    ``stroke_mean_force`` (N: the mean of ``F_n`` over the env steps so far with the pad on the stroke; 0
    before), ``stroke_contact_steps`` (their number), ``surface_deflection`` (m), ``env_stiffness`` (k_s,
    N/m), ``env_height_offset`` (m), ``surface_height`` (m, world z of the unloaded top face) and
    ``predicted_force`` (N: the series model ``K_P k_s / (K_P + k_s) * D`` for the current goal depth D
    below the unloaded surface).

    ## Starting State
    Arm at a ready posture (hand 0.17 m above the nominal table top, pointing down) plus U(-0.02, 0.02)
    rad per joint, at rest; x_d = the hand's pose. Surface stiffness and table height offset sampled from
    the kwargs; the surface unloaded.

    ## Episode End
    Terminated on success, or as a failure once the contact force exceeds ``max_force`` (50 N by default;
    ``info["force_limit_exceeded"]``, no success bonus); truncated after 600 steps (12 s at 50 Hz, the
    registered ``max_episode_steps``), or at once if the physics becomes unstable (NaN/Inf or a MuJoCo
    bad-qacc warning), then with ``info["unstable"] = True`` and the last finite observation.

    ## Arguments
    | kwarg | default | meaning |
    |---|---|---|
    | ``stiffness`` | (200.0, 5000.0) | surface stiffness k_s, N/m (> 0): a float or ``(low, high)`` (uniform) |
    | ``height_offset`` | (-0.01, 0.01) | table height offset, m (in [-0.03, 0.03]): a float or ``(low, high)`` |
    | ``surface_damping`` | 20.0 | damping of the surface spring, N s/m |
    | ``friction`` | 0.3 | pad-surface sliding friction coefficient (0 ... 2) |
    | ``force_target`` | 5.0 | centre of the normal-force band, N (0 < target <= 30) |
    | ``force_tolerance`` | 1.0 | half-width of the band, N (0 < tolerance < force_target) |
    | ``stroke_length`` | 0.2 | stroke length along +y, m (0.05 ... 0.3), centred on the table |
    {common argument rows}

    ## Version History
    * v0: initial release.
    * Unversioned: the optional safety costs ``force_penalty`` and ``torque_penalty`` (0 by default, so v0's
      rewards are unchanged; the PPO baselines train with them), and ``safety_cost`` ("step" by default;
      "peak" charges each cost once per episode, for its peak).
    """

    scene_file = "wipe.xml"
    task_box = TASK_BOX
    observation_size = 13
    progress = ProgressMetric("stroke_coverage", "stroke wiped in band", "%", 100.0)
    track_abs_max = ("normal_force",)
    property_ranges = {"stiffness": (300.0, 3000.0), "height_offset": (-0.01, 0.01)}

    def __init__(
        self,
        stiffness: float | tuple[float, float] = (200.0, 5000.0),
        height_offset: float | tuple[float, float] = (-0.01, 0.01),
        surface_damping: float = 20.0,
        friction: float = 0.3,
        force_target: float = 5.0,
        force_tolerance: float = 1.0,
        stroke_length: float = 0.2,
    ) -> None:
        self.stiffness_range = check_range("stiffness", stiffness, positive=True)
        self.height_range = _height_range(height_offset)
        self.surface_damping = check_nonnegative("surface_damping", surface_damping)
        self.friction = check_nonnegative("friction", friction, upper=2.0)
        self.force_target = check_nonnegative("force_target", force_target, positive=True, upper=30.0)
        self.force_tolerance = check_nonnegative("force_tolerance", force_tolerance, positive=True)
        if self.force_tolerance >= self.force_target:
            raise ValueError(f"force_tolerance must be < force_target ({self.force_target:g} N), "
                             f"got {force_tolerance!r}")  # fmt: skip
        self.stroke_length = check_nonnegative("stroke_length", stroke_length, positive=True,
                                               upper=MAX_STROKE_LENGTH)  # fmt: skip
        if self.stroke_length < 0.05:
            raise ValueError(f"stroke_length must be in [0.05, {MAX_STROKE_LENGTH}] m, got {stroke_length!r}")
        self.n_bins = int(math.ceil(self.stroke_length / BIN_WIDTH - 1e-9))
        self.wiped = np.zeros(self.n_bins, dtype=bool)
        self._wiped_count = 0
        self.stiffness = self.stiffness_range[0]
        self.height = 0.0
        self._s_prev: float | None = None
        self._stroke_force_sum, self._stroke_force_steps = 0.0, 0
        self._step: tuple[float, bool, bool, float] = (0.0, False, False, 0.0)
        self.stroke_start = TABLE_NOMINAL_POS - 0.5 * self.stroke_length * STROKE_DIRECTION
        self.stroke_end = TABLE_NOMINAL_POS + 0.5 * self.stroke_length * STROKE_DIRECTION

    def bind(self, sim) -> None:
        super().bind(sim)
        m = sim.model
        self._joint, self._qadr, self._dof = sim.joint("surface_slide")
        self._table = self.body_id("table")
        self._surface_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "wipe_surface")
        self._probe_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "probe")
        self._pair = self._id(mujoco.mjtObj.mjOBJ_PAIR, "probe_surface")
        self._force6 = np.zeros(6)
        # the nominal stroke is drawn in the scene at +-0.10 m: move its marks to this stroke's ends
        half = 0.5 * self.stroke_length
        m.site_pos[self.site_id("stroke_start")] = -half * STROKE_DIRECTION
        m.site_pos[self.site_id("stroke_end")] = half * STROKE_DIRECTION
        line = self._id(mujoco.mjtObj.mjOBJ_GEOM, "stroke_line")
        m.geom_size[line][1] = half

    # -- hidden properties ------------------------------------------------------------------------
    @property
    def env_stiffness(self) -> float:
        return self.stiffness

    @property
    def surface_height(self) -> float:
        """World z of the unloaded top face (nominal 0.70 m plus the hidden offset)."""
        return float(TABLE_NOMINAL_POS[2] + self.height)

    @property
    def deflection(self) -> float:
        return float(self.sim.data.qpos[self._qadr])

    def predicted_force(self, goal_depth: float, kp: float | None = None) -> float:
        """The static series model: K_P k_s / (K_P + k_s) * D for a goal depth D (m) below the unloaded top."""
        kp = float(self.sim.controller.gains.kp[2]) if kp is None else float(kp)
        return kp * self.stiffness / (kp + self.stiffness) * max(goal_depth, 0.0)

    # -- measurements -----------------------------------------------------------------------------
    def contact_force(self) -> np.ndarray:
        """World force (3,) the pad exerts on the surface, summed over the probe-surface contacts."""
        m, d = self.sim.model, self.sim.data
        total = np.zeros(3)
        for i in range(d.ncon):
            con = d.contact[i]
            geoms = (con.geom1, con.geom2)
            if self._surface_geom not in geoms or self._probe_geom not in geoms:
                continue
            mujoco.mj_contactForce(m, d, i, self._force6)
            frame = con.frame.reshape(3, 3)
            f = frame.T @ self._force6[:3]  # force on geom2 by geom1, world
            total += f if con.geom1 == self._probe_geom else -f
        return total

    def stroke_position(self, point: np.ndarray) -> tuple[float, float]:
        """(position along the stroke from its start, m; distance from the stroke line in the table plane, m)."""
        # the stroke runs along world +y on a table whose normal is world +z: plain floats (this runs every step)
        s = float(point[1]) - float(self.stroke_start[1])
        return s, abs(float(point[0]) - float(self.stroke_start[0]))

    @property
    def coverage(self) -> float:
        return self._wiped_count / self.n_bins

    # -- task hooks -------------------------------------------------------------------------------
    def initialize_episode(self, m: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
        self.stiffness = sample(rng, self.stiffness_range)
        self.height = sample(rng, self.height_range)
        m.jnt_stiffness[self._joint] = self.stiffness
        m.qpos_spring[self._qadr] = 0.0
        m.dof_damping[self._dof] = self.surface_damping
        m.pair_friction[self._pair, 0:2] = self.friction
        m.body_pos[self._table] = TABLE_NOMINAL_POS + self.height * SURFACE_NORMAL
        self.wiped[:] = False
        self._wiped_count = 0
        self._s_prev = None
        self._stroke_force_sum, self._stroke_force_steps = 0.0, 0
        return {"env_stiffness": self.stiffness, "env_height_offset": self.height}

    def _track(self) -> None:
        """Once per env step (and at reset): the true normal force, contact, and the stroke bins it wipes.

        Run from :meth:`observation`, which the env calls once per step before :meth:`potential` and
        :meth:`evaluate`: so the observation's coverage is the one the reward and success of this step see,
        and the bins wiped next step depend only on this step's observation (the tip's stroke position).
        """
        force = self._normal_force()
        touching = self._touching(force)
        in_band = touching and self._in_band(force)
        s, lateral = self.stroke_position(self.tip)
        self._update_wiped(s, lateral, in_band)
        if touching and 0.0 <= s <= self.stroke_length and lateral <= STROKE_CORRIDOR:
            self._stroke_force_sum += force
            self._stroke_force_steps += 1
        self._step = (force, touching, in_band, s)

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        self._track()
        obs = np.empty(self.observation_size)
        # three world vectors (columns: start - hand, end - hand, normal) into the hand frame at once
        columns = np.column_stack((self.stroke_start - hand_pos, self.stroke_end - hand_pos, SURFACE_NORMAL))
        obs[0:9] = (hand_rot.T @ columns).T.reshape(9)
        obs[9] = self.force_target
        obs[10] = self.force_tolerance
        obs[11] = self.coverage
        obs[12] = self.stroke_position(hand_pos)[0] / self.stroke_length
        return obs

    def contact_normal_force(self) -> float:
        """The probe-surface contact force along -normal, N (instantaneous: the light plate's contact chatters)."""
        return float(-(self.contact_force() @ SURFACE_NORMAL))

    def _normal_force(self) -> float:
        """The force the surface's spring and damper carry, N (equal to the contact force at rest)."""
        d = self.sim.data
        force = -float(d.qfrc_spring[self._dof] + d.qfrc_damper[self._dof])
        if d.qpos[self._qadr] >= self.sim.model.jnt_range[self._joint][1] - 1e-3:  # near the rigid table below
            for i in range(d.nefc):
                if d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT and d.efc_id[i] == self._joint:
                    force += float(d.efc_force[i])
        return force

    def _touching(self, force: float) -> bool:
        """The pad on the surface: the tip within 1 mm of the (deflected) top face, and pressing."""
        gap = float(self.tip @ SURFACE_NORMAL) - (self.surface_height - self.deflection)
        return gap < TOUCH_GAP and force > CONTACT_FORCE

    def _in_band(self, force: float) -> bool:
        return abs(force - self.force_target) <= self.force_tolerance

    def potential(self) -> float:
        """Phi of the dense reward (see the class docstring): reach, force in the band, coverage."""
        force, touching, _, _ = self._step
        if self._wiped_count:
            reach = 1.0
        else:
            reach = tolerance(math.dist(self.tip, self.stroke_start), (0.0, 0.01), 0.2)
        pressing = tolerance(abs(force - self.force_target), (0.0, self.force_tolerance), 5.0) if touching else 0.0
        return reach + pressing + 5.0 * self.coverage

    def _update_wiped(self, s: float, lateral: float, good: bool) -> None:
        s_prev = s if self._s_prev is None else self._s_prev
        self._s_prev = s
        if not good or lateral > STROKE_CORRIDOR:
            return
        low, high = min(s, s_prev), max(s, s_prev)
        if high < 0.0 or low > self.stroke_length:
            return
        i0 = max(0, int(math.floor(low / BIN_WIDTH)))
        i1 = min(self.n_bins - 1, int(math.floor(high / BIN_WIDTH)))
        self._wiped_count += int(i1 + 1 - i0 - np.count_nonzero(self.wiped[i0 : i1 + 1]))
        self.wiped[i0 : i1 + 1] = True

    def evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        force, touching, in_band, s = self._step
        coverage = self.coverage
        goal_depth = self.surface_height - float(self.sim.goal_pos[2])
        info = {
            "is_success": bool(coverage >= SUCCESS_COVERAGE - 1e-12),
            "env_stiffness": self.stiffness,
            "env_height_offset": self.height,
            "normal_force": force,
            "contact_normal_force": self.contact_normal_force(),
            "in_contact": bool(touching),
            "force_in_band": bool(in_band),
            "stroke_coverage": coverage,
            "stroke_progress": s / self.stroke_length,
            "stroke_mean_force": self._stroke_force_sum / max(self._stroke_force_steps, 1),
            "stroke_contact_steps": self._stroke_force_steps,
            "surface_deflection": self.deflection,
            "surface_height": self.surface_height,
            "predicted_force": self.predicted_force(goal_depth),
        }
        return {}, info

    def progress_target(self) -> float:
        return SUCCESS_COVERAGE

    def figure_series(self, trace: dict[str, np.ndarray]) -> dict[str, Any]:
        """Hand and goal height above the NOMINAL table top (m): the pad presses below 0."""
        return {"axis_hand": np.asarray(trace["hand_pos"])[:, 2] - TABLE_NOMINAL_POS[2],
                "axis_goal": np.asarray(trace["goal_pos"])[:, 2] - TABLE_NOMINAL_POS[2]}  # fmt: skip


def _height_range(value: Any) -> tuple[float, float]:
    """``height_offset``: a number (m) or a (low, high) pair, each within +-MAX_HEIGHT_OFFSET."""
    limit = MAX_HEIGHT_OFFSET
    message = (f"height_offset must be a number in [-{limit:g}, {limit:g}] m or a (low, high) pair within it, "
               f"got {value!r}")  # fmt: skip
    if isinstance(value, (bool, np.bool_, str)):
        raise ValueError(message)
    if isinstance(value, numbers.Real):
        pair = [value, value]
    else:
        try:
            pair = list(value)
        except TypeError:
            raise ValueError(message) from None
    if len(pair) != 2 or not all(isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) for v in pair):
        raise ValueError(message)
    low, high = float(pair[0]), float(pair[1])
    if not (math.isfinite(low) and math.isfinite(high)) or abs(low) > limit or abs(high) > limit or low > high:
        raise ValueError(message)
    return low, high


# -- the thesis-style report section (impedance-gym report) ------------------------------------------------
REPORT_STIFFNESSES = (200.0, 500.0, 1000.0, 2000.0, 5000.0)  # N/m, at the nominal height
REPORT_HEIGHTS = (-0.01, -0.005, 0.0, 0.005, 0.01)  # m, on the stiff (5000 N/m) surface


def _model_rows(results, param: str, unit: str, predicted) -> tuple[list[str], list[float], list[str]]:
    """Markdown rows (per value: the stationary goal's predicted and measured stroke force, and the moving goal's),
    the relative differences and the values where the stationary goal's success is not what the model says."""
    rows, differences, surprises = [], [], []
    for value in sorted(results[param].unique()):
        at = results[results[param] == value]
        stat = at[at["policy"] == "stationary-goal"]
        move = at[at["policy"] == "moving-goal"]
        f_pred = predicted(float(value))
        f_stat = float(stat["stroke_mean_force"].mean())
        f_move = float(move["stroke_mean_force"].mean())
        differences.append(f_stat / f_pred - 1.0)
        inside = abs(f_pred - 5.0) <= 1.0
        rate = float(stat["is_success"].astype(float).mean())
        if inside != (rate > 0.5):
            surprises.append(f"{value:g} {unit} (model {f_pred:.2f} N, {'inside' if inside else 'outside'} the band; "
                             f"success {rate:.2f}, stroke in band {100 * stat['stroke_coverage'].mean():.0f} %)")
        rows.append(f"| {value:g} | {f_pred:.2f} | {f_stat:.2f} | {100 * differences[-1]:+.1f} % | "
                    f"{100 * stat['stroke_coverage'].mean():.0f} % | {f_move:.2f} | "
                    f"{100 * move['stroke_coverage'].mean():.0f} % |")  # fmt: skip
    return rows, differences, surprises


def wipe_report(ctx) -> str:
    """The Wipe-v0 section of ``impedance-gym report``: sweeps of the hidden stiffness and height offset."""
    from impedance_gym.policies.wipe import KP

    depth = 5.0 / KP  # the stationary-goal script's goal depth below the nominal top (default 5 N target)

    def series(k: float, h: float) -> float:
        return KP * k / (KP + k) * (depth + h)

    def header(p: str) -> str:
        return (f"| {p} | predicted F (N) | stationary: measured F (N) | difference | stationary: stroke in band | "
                "moving: measured F (N) | moving: stroke in band |\n|---|---|---|---|---|---|---|")  # fmt: skip

    res_k, sum_k = ctx.sweep("Wipe-v0", "stiffness", REPORT_STIFFNESSES, "wipe_stiffness",
                             env_kwargs={"height_offset": 0.0})  # fmt: skip
    res_h, sum_h = ctx.sweep("Wipe-v0", "height_offset", REPORT_HEIGHTS, "wipe_height",
                             env_kwargs={"stiffness": 5000.0})  # fmt: skip
    rows_k, diff_k, odd_k = _model_rows(res_k, "stiffness", "N/m", lambda k: series(k, 0.0))
    rows_h, diff_h, odd_h = _model_rows(res_h, "height_offset", "m", lambda h: series(5000.0, h))
    worst = 100 * max(abs(d) for d in (*diff_k, *diff_h))
    moving = [bool(v) for res in (res_k, res_h) for v in res[res["policy"] == "moving-goal"]["is_success"]]
    odd = [*(f"k = {v}" for v in odd_k), *(f"h = {v}" for v in odd_h)]
    peak = max(float(res[res["policy"] == "moving-goal"]["peak_force"].max()) for res in (res_k, res_h))
    text = [
        "## Wipe-v0: normal force in a band on a table of unknown height and stiffness\n",
        "The pad (the probe tip) wipes a 0.20 m stroke and must hold 5 +- 1 N along >= 90 % of it. At rest the "
        "arm's K_P and the surface's k act in series, so a goal depth D below the unloaded top gives "
        "F = K_P k / (K_P + k) D. The stationary goal assumes a rigid table at the nominal height: "
        f"D = 5 N / K_P = {1e3 * depth:.1f} mm below the nominal top, i.e. D + h below the real one (h the hidden "
        "height offset). The moving goal sets x_d = x_e - lambda n from the hand and integrates the sensed force "
        "error into lambda. 'Measured F' is the mean, over the env steps with the pad on the stroke, of the force "
        "the surface carries; the model is static, the stroke adds friction and the surface's damper.\n",
        "### Surface stiffness (nominal height)\n",
        ctx.table(sum_k, "stiffness", "N/m") + "\n",
        header("k (N/m)"), *rows_k, "",
        "### Height offset (stiff surface, 5000 N/m)\n",
        ctx.table(sum_h, "height_offset", "m") + "\n",
        header("h (m)"), *rows_h, "",
        f"Model vs measurement: the stationary goal's mean stroke force is within {worst:.1f} % of the static "
        f"series model at every point; the moving goal succeeded in {sum(moving)} of {len(moving)} "
        "episodes. Where the stationary goal's success is not what the model's mean force predicts: "
        + ("; ".join(odd) if odd else "nowhere") + ". The force along the stroke fluctuates by about +-0.5 N "
        "in the demo figure (stick-slip of the pad on the sheared mat), so a model force near a band edge "
        "fails part of the stroke. "
        "With K_P = 150 N/m a +-1 cm height error alone moves the force by only +-1.5 N: the arm's compliance "
        "dominates on a stiff table, and the band (+-1 N) is set narrower than the +-3 N of the issue for that "
        f"reason. The moving goal's peak force (at most {peak:.1f} N over both sweeps) is its first touch, before "
        "the stroke starts.\n",
    ]
    return "\n".join(text)


WipeEnv = register_task(
    WipeTask, env_id="Wipe-v0", max_episode_steps=600, policies="impedance_gym.policies.wipe",
    experiments=(Experiment("wipe", "Wipe-v0", "5.2 (moving goal; here on the normal force)", (-0.01, 0.01), "m",
                            "wipe_demo.png", kwargs={"stiffness": 5000.0}, param="height_offset",
                            phases={2: "press", 3: "stroke starts"}, report=wipe_report),),
)  # fmt: skip
