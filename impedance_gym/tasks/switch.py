"""SwitchToggle-v0: press a rocker light switch from off to on over its over-centre detent, then let go."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from impedance_gym.registration import register_task
from impedance_gym.rewards import tolerance
from impedance_gym.tasks.base import Experiment, ProgressMetric, Task, moment_about_axis, sample
from impedance_gym.validation import check_nonnegative, check_range, check_vector

SWITCH_NOMINAL_POS = np.array([0.62, 0.0, 0.70])  # world position of the switch mount (desk top)
TASK_BOX = (np.array([0.40, -0.30, 0.60]), np.array([0.85, 0.30, 1.05]))  # goal positions, world (m)
PRESS_DIRECTION = np.array([0.0, 0.0, -1.0])  # world: the switch faces up
PIVOT_AXIS = np.array([0.0, 1.0, 0.0])  # world: + takes the rocker's +x end down (off -> on)

# geometry of assets/switch_toggle.xml (read back from the compiled model in bind, and checked there)
PIVOT_HEIGHT = 0.010  # m: the hinge above the mount
PRESS_ARM = 0.015  # m: the press point (site press_point) from the pivot along the rocker
PADDLE_TOP = 0.006  # m: the paddle's top face above the pivot (rocker frame)
PAD_STIFFNESS = 5000.0  # N/m: the paddle face's give (slide joint paddle_give)
PROBE_RADIUS = 0.005  # m: the probe's round end (geom probe of baxter_arm.xml; site ee is its lowest point)

SPRING_ARM = 0.004  # m: tendon site on the rocker above the pivot (site spring_rocker)
SPRING_ANCHOR = 0.020  # m: fixed tendon anchor below the pivot (site spring_anchor)
PRELOAD_FRACTION = 0.25  # tendon stretch at a stop, as a fraction of the extra stretch at the centre
ON_FRACTION = 0.9  # on: the rocker angle >= 90 % of the half throw (the +x stop)
RELEASE_CLEARANCE = 0.005  # m: released: the probe tip at least this far from the paddle
OFF_STOP_MARGIN = 0.01  # rad: press_torque_max counts the rocker this far off its off stop
MIN_THROW, MAX_THROW = 0.1, 0.6  # rad: the full travel, stop to stop
MAX_DETENT_TORQUE = 0.2  # N m: more than the moving goal's 15 N can push at 15 mm
MAX_SWITCH_OFFSET = 0.1  # m: largest half-width of switch_pos_range

# task part of the observation, after the shared part (impedance_gym.observations.OBS)
SWITCH_OBS = {
    "press_rel_pos": slice(39, 42),
    "press_rel_axis": slice(42, 45),
    "pivot_rel_pos": slice(45, 48),
    "toggled": 48,
}


# -- the over-centre spring: a straight tendon between a rocker site and a fixed anchor -------------
def spring_length(theta, arm: float, anchor: float):
    """Tendon length (m) at rocker angle ``theta``: site ``arm`` above the pivot, anchor ``anchor`` below."""
    return np.sqrt(arm**2 + anchor**2 + 2.0 * arm * anchor * np.cos(theta))


def spring_torque(theta, stiffness: float, rest_length: float, arm: float, anchor: float):
    """Generalised force of the spring on the hinge (N m, + turns +theta): tau = k (L - L0) a c sin(theta) / L.

    From U = k (L - L0)^2 / 2 and dL/dtheta = -a c sin(theta) / L. With the spring stretched (L > L0) it
    pushes the rocker away from the centre: theta = 0 is the unstable equilibrium between two stable stops.
    """
    length = spring_length(theta, arm, anchor)
    return stiffness * (length - rest_length) * arm * anchor * np.sin(theta) / length


def rest_length_for(half_throw: float, arm: float, anchor: float) -> float:
    """Spring length L0 that leaves the spring stretched by PRELOAD_FRACTION of (L(0) - L(stop)) at a stop."""
    at_stop, at_centre = spring_length(half_throw, arm, anchor), spring_length(0.0, arm, anchor)
    return float(at_stop - PRELOAD_FRACTION * (at_centre - at_stop))


def detent_profile(half_throw: float, rest_length: float, arm: float, anchor: float, n: int = 20001):
    """(angle, torque per unit stiffness) of the detent peak: the largest torque on the way off-stop -> centre."""
    theta = np.linspace(0.0, half_throw, n)
    per_k = spring_torque(theta, 1.0, rest_length, arm, anchor)
    i = int(np.argmax(per_k))
    return float(theta[i]), float(per_k[i])


def surface_height(theta, x: float = PRESS_ARM):
    """Height (m) of the paddle's top face above the press point's centre position, at horizontal distance
    ``x`` from the pivot (towards +x), with the rocker at ``theta``."""
    along = (x - PADDLE_TOP * np.sin(theta)) / np.cos(theta)  # coordinate along the rocker
    return -along * np.sin(theta) + PADDLE_TOP * (np.cos(theta) - 1.0)


def static_hand_torque(theta, depth: float, kp: float = 150.0):
    """The static model's torque (N m) about the hinge of a hand whose goal is ``depth`` below the press point's
    centre position, pressing straight down on the paddle at rocker angle ``theta``.

    The probe tip stays above the press point's centre position (horizontal distance PRESS_ARM from the pivot);
    its round end (PROBE_RADIUS) touches the tilted paddle ``r sin(-theta)`` further out, at
    ``x_c = PRESS_ARM - r sin(theta)``, and ``r (1 - cos(theta))`` above the tip. The push is
    ``F = K (surface_height(theta, x_c) - r (1 - cos(theta)) + depth)`` with ``K`` = K_P in series with the
    paddle face (PAD_STIFFNESS), vertical (the hand's lateral impedance holds it over the press point), and its
    torque ``x_c F``. Left out: the contact's own penetration (0.1-0.2 mm at 5 N) and friction.
    """
    stiff = 1.0 / (1.0 / kp + 1.0 / PAD_STIFFNESS)
    contact_x = PRESS_ARM - PROBE_RADIUS * np.sin(theta)
    push = stiff * (surface_height(theta, contact_x) - PROBE_RADIUS * (1.0 - np.cos(theta)) + depth)
    return contact_x * push


def press_equilibrium(depth: float, stiffness: float, rest_length: float, arm: float, anchor: float,
                      half_throw: float, kp: float = 150.0, n: int = 20001) -> float | None:  # fmt: skip
    """Where a goal ``depth`` below the press point's centre position stops the rocker (static model), or None.

    Quasi-static: the rocker leaves the off stop and turns until the hand's torque (:func:`static_hand_torque`)
    meets the spring's resisting torque ``-spring_torque(theta)``; the first angle from the off stop where it
    does is the equilibrium (returned, rad). None if the hand out-pushes the spring up to the centre.
    """
    theta = np.linspace(-half_throw, 0.0, n)
    available = static_hand_torque(theta, depth, kp)
    resisting = -spring_torque(theta, stiffness, rest_length, arm, anchor)
    short = np.flatnonzero(available <= resisting)
    return float(theta[short[0]]) if short.size else None


class SwitchToggleTask(Task):
    """Toggle a rocker light switch (an over-centre mechanism) with a Baxter arm under fixed-stiffness impedance.

    ## Description
    A 7-DOF Baxter arm (torque-controlled, peak torques 50/15 N m) stands in front of a desk with a rocker
    light switch (40 x 24 mm paddle on a hinge 10 mm above its plate). Every physics step (1 ms) applies the
    task-space impedance law with K_P = 150, K_D = 22.5, M_d = 1 on all six axes
    (:mod:`impedance_gym.controller`); the policy moves the desired pose x_d. The switch is bistable: a
    stretched spring (MuJoCo spatial tendon ``toggle_spring``, site 4 mm above the pivot on the rocker to an
    anchor 20 mm below it) pulls across the pivot, holding the rocker on whichever end stop it is nearer.
    The spring is a tendon because MuJoCo evaluates it inside every 1 ms physics step; the task's hooks run
    once per 20 ms env step (the substeps never call task code), too coarse for a computed over-centre torque
    on a rocker that snaps over in a few milliseconds. Pressing the raised (+x) end 15 mm from the pivot, the
    hand meets the spring torque ``tau(theta) = k (L - L0) a c sin(theta) / L``
    (``L = sqrt(a^2 + c^2 + 2 a c cos(theta))``): it rises from the holding torque at the off stop to the
    detent peak (about a third of the way to the centre), falls to zero at the centre and then snaps the
    rocker onto the on stop. The detent peak torque and the throw are
    hidden from the observation (``info["env_detent_torque"]``, ``info["env_throw"]``; the spring stiffness k that
    realises them in ``info["env_stiffness"]``). A goal placed once either stalls before the detent (too
    shallow for a stiff switch) or snaps through and keeps pressing the paddle on its end stop; the
    ``moving-goal`` script presses until the force collapses past the detent, then retracts.
    Per-step ``info`` also holds ``rocker_angle`` (rad), ``spring_torque`` (the tendon's torque on the hinge,
    MuJoCo's ``qfrc_spring``), ``predicted_torque`` (the formula's resisting torque ``-tau`` at the current
    angle), ``hand_torque`` (the moment of the measured wrench about the hinge axis: moment about the tip
    plus ``(tip - pivot) x force``; it equals ``predicted_torque`` in a quasi-static press), ``press_torque_max``
    (its largest value this episode with the rocker between its off stop and the centre: the detent as the
    hand felt it) and ``tip_clearance`` (m). The scene adds a ``closeup`` camera on the switch.

    ## Action Space
    {action space}

    ## Observation Space
    ``Box(-inf, inf, (49,), float64)``, all measured (noisy if ``joint_noise_std``/``ft_noise_std``):

    | index | content | unit / frame |
    |---|---|---|
    {shared observation rows}
    | 39-41 | press point on the paddle with the rocker at its centre (angle 0) relative to the hand | m, hand frame |
    | 42-44 | press direction (into the switch plate) | unit vector, hand frame |
    | 45-47 | rocker pivot (on the hinge axis) relative to the hand | m, hand frame |
    | 48 | toggled: 1 once the rocker has reached the on stop this episode (``info["toggled"]``), else 0 | flag |

    The rocker angle is not observed (its off stop would give the throw away); the wrench and the hand's
    position tell where the paddle is.

    ## Rewards
    ``dense`` (default): the shared potential-based form (``impedance_gym.env.InteractionEnv._dense_reward``),
    ``reward = (Phi_t - Phi_t-1) + 10 success - ctrl``. Before the toggle ``Phi = reach + 2 travel`` with
    ``reach = tolerance(|tip - press point|, (0, 3 mm), margin 0.2 m)`` (the press point where it is now) and
    ``travel`` = (angle + throw/2) / throw in [0, 1]; after it ``Phi = 5 + 2 min(1, clearance / 5 mm)`` with
    ``clearance`` the probe tip's distance from the paddle. ``ctrl = 0.1 min(1, max(0, max_torque_ratio -
    0.9))``. ``info["reward_shaping"]``, ``info["reward_success"]``, ``info["reward_ctrl"]`` hold the terms
    and ``info["reward_potential"]`` Phi. ``sparse``: 1 on the success step, else 0.
    {safety costs}

    ## Success (``info["is_success"]``)
    ``info["toggled"]`` latches once the rocker angle has reached 90 % of the half throw (checked every physics
    step). Success is the first step at which the rocker is on (angle >= 90 % of the half throw) and released:
    the probe tip at least 5 mm from the paddle (``info["tip_clearance"]``; no contact). The episode
    terminates on success.

    ## Starting State
    Arm at a ready posture (hand 0.17 m above the desk, pointing down) plus U(-0.02, 0.02) rad per joint,
    at rest; x_d = the hand's pose. The rocker at rest on its off stop (angle -throw/2, the +x end raised).
    Detent torque, throw and the switch's position sampled from the kwargs; the spring's stiffness and
    length follow: ``L0 = L(throw/2) - 0.25 (L(0) - L(throw/2))`` (the holding torque on a stop is about 45 %
    of the detent) and ``k`` such that the peak of ``tau`` over [0, throw/2] is ``detent_torque``.

    ## Episode End
    Terminated on success, or as a failure once the contact force exceeds ``max_force`` (50 N by default;
    ``info["force_limit_exceeded"]``, no success bonus); truncated after 400 steps (8 s at 50 Hz, the
    registered ``max_episode_steps``), or at once if the physics becomes unstable (NaN/Inf or a MuJoCo
    bad-qacc warning), then with ``info["unstable"] = True`` and the last finite observation.

    ## Arguments
    | kwarg | default | meaning |
    |---|---|---|
    | ``detent_torque`` | 0.04 | detent peak torque, N m (in (0, 0.2]); a float or ``(low, high)`` sampled per reset |
    | ``throw`` | 0.35 | rocker travel stop to stop, rad (in [0.1, 0.6]); a float or ``(low, high)`` sampled per reset |
    | ``damping`` | 0.002 | rocker hinge damping, N m s/rad |
    | ``switch_pos_range`` | (0.03, 0.03, 0.0) | half-widths (m, each <= 0.1) of the uniform offset of the switch |
    {common argument rows}

    ## Version History
    * v0: initial release.
    * Unversioned: the optional safety costs ``force_penalty`` and ``torque_penalty`` (0 by default, so v0's
      rewards are unchanged; the PPO baselines train with them), and ``safety_cost`` ("step" by default;
      "peak" charges each cost once per episode, for its peak).
    """

    scene_file = "switch_toggle.xml"
    task_box = TASK_BOX
    observation_size = 10
    tracked_joints = ("rocker_hinge",)  # running max of the angle: the toggle latch
    property_ranges = {"detent_torque": (0.02, 0.12), "throw": (0.25, 0.45)}
    progress = ProgressMetric("rocker_angle", "rocker angle", "deg", 180.0 / math.pi, episode_key="rocker_max_angle",
                              angle=True)  # fmt: skip

    def __init__(
        self,
        detent_torque: float | tuple[float, float] = 0.04,
        throw: float | tuple[float, float] = 0.35,
        damping: float = 0.002,
        switch_pos_range: tuple[float, float, float] = (0.03, 0.03, 0.0),
    ) -> None:
        self.detent_torque_range = check_range("detent_torque", detent_torque, positive=True, upper=MAX_DETENT_TORQUE)
        self.throw_range = check_range("throw", throw, positive=True, upper=MAX_THROW)
        if self.throw_range[0] < MIN_THROW:
            raise ValueError(f"throw must be in [{MIN_THROW}, {MAX_THROW}] rad, got {throw!r}")
        self.rocker_damping = check_nonnegative("damping", damping)
        self.switch_pos_range = check_vector("switch_pos_range", switch_pos_range, 3, upper=MAX_SWITCH_OFFSET)
        self.detent_torque = self.detent_torque_range[0]
        self.throw = self.throw_range[0]
        self.switch_pos = SWITCH_NOMINAL_POS.copy()
        self.press_torque_max = 0.0

    def bind(self, sim) -> None:
        super().bind(sim)
        m = sim.model
        self._joint, self._qadr, self._dof = sim.joint("rocker_hinge")
        self._base = self.body_id("switch_base")
        self._rocker = self.body_id("rocker")
        self._paddle = self._id(mujoco.mjtObj.mjOBJ_GEOM, "paddle")
        self._tendon = self._id(mujoco.mjtObj.mjOBJ_TENDON, "toggle_spring")
        # the spring's geometry, from the scene: site on the rocker a above the pivot, anchor c below it
        self.spring_arm = float(m.site_pos[self.site_id("spring_rocker")][2])
        self.spring_anchor = float(m.body_pos[self._rocker][2] - m.site_pos[self.site_id("spring_anchor")][2])
        press = m.site_pos[self.site_id("press_point")]
        _, _, pad = sim.joint("paddle_give")
        if not (math.isclose(float(m.body_pos[self._rocker][2]), PIVOT_HEIGHT)
                and math.isclose(self.spring_arm, SPRING_ARM) and math.isclose(self.spring_anchor, SPRING_ANCHOR)
                and np.allclose(press, (PRESS_ARM, 0.0, PADDLE_TOP))
                and math.isclose(float(m.jnt_stiffness[m.dof_jntid[pad]]), PAD_STIFFNESS)
                and math.isclose(float(m.geom_size[self._id(mujoco.mjtObj.mjOBJ_GEOM, "probe")][0]), PROBE_RADIUS)):
            raise ValueError(f"{self.scene_file}: the rocker geometry differs from tasks/switch.py's constants")

    # -- the hidden mechanism ----------------------------------------------------------------------
    @property
    def half_throw(self) -> float:
        return 0.5 * self.throw

    @property
    def spring_stiffness(self) -> float:
        return float(self.sim.model.tendon_stiffness[self._tendon])

    @property
    def spring_rest_length(self) -> float:
        return float(self.sim.model.tendon_lengthspring[self._tendon][0])

    def spring_torque(self, theta):
        """The over-centre spring's torque on the hinge at ``theta`` (formula, this episode's spring)."""
        return spring_torque(theta, self.spring_stiffness, self.spring_rest_length, self.spring_arm,
                             self.spring_anchor)  # fmt: skip

    def detent_angle(self) -> float:
        """The angle (rad, < 0: on the off side) at which the resisting torque peaks."""
        theta, _ = detent_profile(self.half_throw, self.spring_rest_length, self.spring_arm, self.spring_anchor)
        return -theta

    # -- geometry the policy may know ---------------------------------------------------------------
    @property
    def pivot(self) -> np.ndarray:
        return self.switch_pos + PIVOT_HEIGHT * -PRESS_DIRECTION

    @property
    def press_point_centre(self) -> np.ndarray:
        """World position of the press point with the rocker at angle 0."""
        return self.pivot + np.array([PRESS_ARM, 0.0, PADDLE_TOP])

    def press_point(self, theta: float) -> np.ndarray:
        """World position of the press point at rocker angle ``theta``."""
        c, s = math.cos(theta), math.sin(theta)
        return self.pivot + np.array([c * PRESS_ARM + s * PADDLE_TOP, 0.0, -s * PRESS_ARM + c * PADDLE_TOP])

    @property
    def rocker_angle(self) -> float:
        return float(self.sim.data.qpos[self._qadr])

    def tip_clearance(self) -> float:
        """Distance (m) from the probe tip (site ee) to the paddle box (negative inside it)."""
        d = self.sim.data
        rot = d.geom_xmat[self._paddle].reshape(3, 3)
        local = np.abs(rot.T @ (self.tip - d.geom_xpos[self._paddle])) - self.sim.model.geom_size[self._paddle]
        return float(np.linalg.norm(np.maximum(local, 0.0)) + min(float(local.max()), 0.0))

    def hand_torque(self) -> float:
        """Moment (N m) about the hinge axis of the measured wrench the hand exerts (+ turns the rocker on)."""
        return moment_about_axis(self.sim.measured_wrench, self.tip, self.pivot, PIVOT_AXIS)

    # -- task hooks ---------------------------------------------------------------------------------
    def initialize_episode(self, m: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
        self.detent_torque = sample(rng, self.detent_torque_range)
        self.throw = sample(rng, self.throw_range)
        half = self.half_throw
        rest = rest_length_for(half, self.spring_arm, self.spring_anchor)
        _, per_k = detent_profile(half, rest, self.spring_arm, self.spring_anchor)
        m.tendon_stiffness[self._tendon] = self.detent_torque / per_k
        m.tendon_lengthspring[self._tendon] = (rest, rest)
        m.jnt_range[self._joint] = (-half, half)
        m.dof_damping[self._dof] = self.rocker_damping
        self.switch_pos = SWITCH_NOMINAL_POS + rng.uniform(-1.0, 1.0, 3) * self.switch_pos_range
        m.body_pos[self._base] = self.switch_pos
        data.qpos[self._qadr] = -half  # at rest on the off stop
        self.press_torque_max = 0.0
        return {"env_detent_torque": self.detent_torque, "env_throw": self.throw,
                "env_stiffness": self.spring_stiffness}  # fmt: skip

    @property
    def max_angle(self) -> float:
        """The largest rocker angle seen at any physics step of the episode."""
        return self.tracked_max(0)

    @property
    def toggled(self) -> bool:
        return self.max_angle >= ON_FRACTION * self.half_throw

    def progress_target(self) -> float:
        return ON_FRACTION * self.half_throw

    def figure_series(self, trace: dict[str, np.ndarray]) -> dict[str, Any]:
        """Hand and goal along the press direction: + above the press point at angle 0, -limit the on stop."""
        ref = self.press_point_centre
        return {"axis_hand": -(trace["hand_pos"] - ref) @ PRESS_DIRECTION,
                "axis_goal": -(trace["goal_pos"] - ref) @ PRESS_DIRECTION,
                "axis_limit": np.float64(PRESS_ARM * math.sin(self.half_throw))}  # fmt: skip

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        obs = np.zeros(self.observation_size)
        obs[:3] = hand_rot.T @ (self.press_point_centre - hand_pos)
        obs[3:6] = hand_rot.T @ PRESS_DIRECTION
        obs[6:9] = hand_rot.T @ (self.pivot - hand_pos)
        obs[9] = float(self.toggled)  # the latch the reward depends on: keeps the MDP Markov
        return obs

    def potential(self) -> float:
        """Phi of the dense reward (see the class docstring): rises along approach, press and release."""
        if self.toggled:
            return 5.0 + 2.0 * min(1.0, max(0.0, self.tip_clearance() / RELEASE_CLEARANCE))
        theta = self.rocker_angle
        travel = min(max((theta + self.half_throw) / self.throw, 0.0), 1.0)
        return tolerance(math.dist(self.tip, self.press_point(theta)), (0.0, 0.003), 0.2) + 2.0 * travel

    def evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        theta = self.rocker_angle
        clearance = self.tip_clearance()
        on = theta >= ON_FRACTION * self.half_throw
        released = clearance >= RELEASE_CLEARANCE
        hand = self.hand_torque()
        if -self.half_throw + OFF_STOP_MARGIN < theta < 0.0:  # off its stop, before the centre
            self.press_torque_max = max(self.press_torque_max, hand)
        info = {
            "is_success": bool(on and released),
            "toggled": bool(self.toggled),
            "switch_on": bool(on),
            "released": bool(released),
            "rocker_angle": theta,
            "rocker_max_angle": self.max_angle,
            "spring_torque": float(self.sim.data.qfrc_spring[self._dof]),
            "hand_torque": hand,
            "predicted_torque": -float(self.spring_torque(theta)),
            "press_torque_max": self.press_torque_max,
            "tip_clearance": clearance,
            "env_detent_torque": self.detent_torque,
            "env_throw": self.throw,
            "env_stiffness": self.spring_stiffness,
            "switch_pos": self.switch_pos.copy(),
        }
        return {}, info


# -- the thesis-style experiment: stationary vs moving goal over the detent torque --------------------------
REPORT_DETENTS = (0.01, 0.02, 0.04, 0.08, 0.12, 0.16)  # N m
REPORT_THROW = 0.35  # rad
FIXED_POSE = {"switch_pos_range": (0.0, 0.0, 0.0)}


def stationary_goal_depth() -> float:
    """Where the stationary-goal script puts x_d: this far below the press point's centre position (m)."""
    from impedance_gym.policies.switch import NOMINAL_HALF_THROW, PRESS_DEPTH

    return PRESS_ARM * math.sin(NOMINAL_HALF_THROW) + PRESS_DEPTH


def static_prediction(detent_torque: float, throw: float) -> float | None:
    """The static model's stall angle for the stationary goal (rad), or None if it should push through."""
    half = 0.5 * throw
    arm, anchor = SPRING_ARM, SPRING_ANCHOR
    rest = rest_length_for(half, arm, anchor)
    stiffness = detent_torque / detent_profile(half, rest, arm, anchor)[1]
    return press_equilibrium(stationary_goal_depth(), stiffness, rest, arm, anchor, half)


def _torque_figure(path, detents=(0.04, 0.12)) -> dict[float, float]:
    """The torque-angle curve: formula, the scene's qfrc_spring, and the moving goal's measured hand torque.

    Returns, per detent torque, the largest |hand torque - formula| over the moving goal's env steps with the
    rocker between its off stop and the detent peak, as a fraction of the detent torque.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from impedance_gym.evaluation.episodes import make_env_and_policy, run_episode

    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    deviation = {}
    for detent, colour in zip(detents, ("tab:blue", "tab:red"), strict=False):
        env, policy = make_env_and_policy("SwitchToggle-v0", "moving-goal",
                                          {**FIXED_POSE, "throw": REPORT_THROW, "detent_torque": detent})  # fmt: skip
        try:
            trace = run_episode(env, policy, 0, record=True).trace
            task, m = env.unwrapped.task, env.unwrapped.model
            half = task.half_throw
            grid = np.linspace(-half, half, 201)
            ax.plot(np.degrees(grid), -task.spring_torque(grid), color=colour, lw=1.2,
                    label=f"formula -tau(theta), detent {detent:g} N m")  # fmt: skip
            data = mujoco.MjData(m)
            samples = np.linspace(-half, half, 15)
            scene = []
            for theta in samples:
                data.qpos[task._qadr] = theta
                mujoco.mj_forward(m, data)
                scene.append(-data.qfrc_spring[task._dof])
            ax.plot(np.degrees(samples), scene, "o", mfc="none", color=colour, ms=6,
                    label="scene: -qfrc_spring at fixed angles")  # fmt: skip
            angle, hand = np.asarray(trace["rocker_angle"], float), np.asarray(trace["hand_torque"], float)
            pressing = (angle > -half + OFF_STOP_MARGIN) & (angle < 0.0)
            ax.plot(np.degrees(angle[pressing]), hand[pressing], "x", color=colour, ms=5,
                    label="moving goal: measured wrench's moment about the hinge")  # fmt: skip
            before = pressing & (angle <= task.detent_angle())  # the quasi-static part, up to the detent peak
            error = np.abs(hand[before] + task.spring_torque(angle[before])) / detent
            deviation[detent] = float(error.max()) if before.any() else math.nan
        finally:
            env.close()
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("rocker angle (deg; off stop left, on stop right)")
    ax.set_ylabel("torque resisting the press (N m)")
    ax.set_title("SwitchToggle-v0: the over-centre spring, formula vs scene vs measured")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return deviation


def _report(ctx) -> str:
    """The report section: a detent-torque sweep, the analytic detent and static stall beside the measurement."""
    results, summary = ctx.sweep("SwitchToggle-v0", "detent_torque", REPORT_DETENTS, "switch_sweep",
                                 env_kwargs={**FIXED_POSE, "throw": REPORT_THROW})  # fmt: skip
    deviation = _torque_figure(ctx.out / "switch_torque_curve.png")
    lines = [
        "\n## SwitchToggle-v0: an over-centre light switch (new task; the moving goal of thesis §4.3.1)\n",
        "A rocker on a hinge with a stretched spring (a MuJoCo spatial tendon, stiffness k and rest length L0)",
        "from a site a = 4 mm above the pivot to an anchor c = 20 mm below it: tau(theta) = k (L - L0) a c",
        "sin(theta) / L with L = sqrt(a^2 + c^2 + 2 a c cos(theta)). A press from the off stop meets a resisting",
        "torque that rises to the detent peak, falls to zero at the centre and then snaps the rocker over. The",
        f"sweep varies the detent peak torque (throw {REPORT_THROW:g} rad, fixed pose; {ctx.episodes} episodes per",
        "point, no force limit). Success: the rocker on and the probe at least 5 mm off the paddle.\n",
        ctx.table(summary, "detent_torque", "N m", {"mean_time_to_success": "mean time to success (s)"}),
        "\n![switch torque curve](switch_torque_curve.png)\n",
        "The figure: the formula's resisting torque, the scene's spring torque (MuJoCo qfrc_spring with the",
        "rocker set to fixed angles) and the moment of the measured wrench about the hinge at every env step of",
        "a moving-goal episode while the rocker turns from its off stop towards the centre. Up to the detent",
        "peak the measurement follows the formula to within "
        + ", ".join(f"{100 * d:.1f} % of the detent at {k:g} N m" for k, d in deviation.items())
        + " (largest difference over the env steps; the rocker's damping and inertia while it turns); the",
        "crosses past the peak are samples during the snap, when the paddle accelerates away from the probe",
        "and the static balance no longer holds.",
        "\nAnalytic prediction beside the measurement. *Felt detent*: the moving goal's largest measured",
        "moment about the hinge (wrench moment about the tip + (tip - pivot) x force) while the rocker is between",
        "its off stop and the centre (mean over episodes), against the formula's peak. *Static model*: a goal",
        f"{1e3 * stationary_goal_depth():.1f} mm below the press point's centre position pushing straight down",
        "through K_P = 150 N/m in series with the paddle face (5000 N/m), the probe's round end touching the",
        "tilted paddle about 15 mm from the pivot (static_hand_torque): where it stops",
        "the rocker (rad), or 'through' if it out-pushes the spring; beside it what the stationary goal did.\n",
        "| detent (N m) | felt detent, moving goal (N m) | difference | static model, stationary goal | "
        "stationary goal toggled | stationary final angle (rad) | its final hand torque vs the spring's there (N m) |",
        "|---|---|---|---|---|---|---|",
    ]
    disagreements = []
    for detent in REPORT_DETENTS:
        rows = results[(results["detent_torque"] == detent)]
        moving, still = rows[rows["policy"] == "moving-goal"], rows[rows["policy"] == "stationary-goal"]
        felt = float(moving["press_torque_max"].mean())
        predicted = static_prediction(detent, REPORT_THROW)
        toggled = float(still["toggled"].mean())
        angle = float(still["rocker_angle"].mean())
        stalled = still[~still["toggled"].astype(bool)]
        balance = "-"
        if len(stalled):
            on_stop = bool((stalled["rocker_angle"] < -REPORT_THROW / 2 + 0.002).all())
            balance = f"{stalled['hand_torque'].mean():.4f} vs {stalled['predicted_torque'].mean():.4f}"
            if on_stop:
                model_torque = float(static_hand_torque(-REPORT_THROW / 2, stationary_goal_depth()))
                balance += f" (on the stop, which takes the rest; static model's hand torque {model_torque:.4f})"
        model = "through" if predicted is None else f"stalls at {predicted:.3f}"
        lines.append(f"| {detent:g} | {felt:.4f} | {100 * (felt / detent - 1):+.1f} % | {model} | "
                     f"{toggled:.2f} | {angle:.3f} | {balance} |")  # fmt: skip
        if (predicted is None) != (toggled > 0.5):
            disagreements.append(f"{detent:g} N m (static model: {model}; the stationary goal "
                                 f"{'toggled' if toggled > 0.5 else 'stalled'})")  # fmt: skip
    lines.append("")
    lines.append("The felt detent is the formula's plus what moving the rocker costs: it turns while pressed "
                 "(damping 0.002 N m s/rad at 0.3-1 rad/s adds 0.0006-0.002 N m), most visible at the smallest "
                 "detents, where the first touch (K_P lambda = 0.75 N at 15 mm) already exceeds the detent; a "
                 "felt detent below the formula would mean the last rise of lambda carried the rocker over "
                 "between two 50 Hz samples.")  # fmt: skip
    if disagreements:
        lines.append("Disagreements of the static model with the stationary goal: " + "; ".join(disagreements)
                     + ". The script moves x_d to its target at 0.2 m/s, so the hand reaches the paddle moving "
                     "and its impact carries the rocker further than the static balance.")  # fmt: skip
    else:
        lines.append("The static model predicts every stationary-goal outcome (stall or push-through).")
    return "\n".join(lines) + "\n"


SwitchToggleEnv = register_task(
    SwitchToggleTask, env_id="SwitchToggle-v0", max_episode_steps=400, policies="impedance_gym.policies.switch",
    experiments=(Experiment("switch", "SwitchToggle-v0", "4.3.1", (0.02, 0.12), "N m", "switch_toggle_demo.png",
                            kwargs=FIXED_POSE, phases={2: "press starts", 3: "retract starts"},
                            param="detent_torque", report=_report),),
)  # fmt: skip
