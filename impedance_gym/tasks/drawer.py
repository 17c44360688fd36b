"""DrawerPull-v0: grasp a drawer's handle and pull the drawer out along its slide against unknown friction."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from impedance_gym.registration import register_task
from impedance_gym.rewards import tolerance
from impedance_gym.tasks.base import Experiment, GraspSpec, ProgressMetric, SpringJoint, Task
from impedance_gym.validation import check_nonnegative, check_range, check_vector

HANDLE_NOMINAL_POS = np.array([0.74, 0.0, 0.80])  # world: the handle's grasp point with the drawer shut
PULL_AXIS = np.array([-1.0, 0.0, 0.0])  # world: the opening direction of the slide (toward the robot)
APPROACH_AXIS = np.array([math.sqrt(0.5), 0.0, -math.sqrt(0.5)])  # world: the handle site's z axis
TASK_BOX = (np.array([0.35, -0.30, 0.65]), np.array([0.90, 0.30, 1.10]))  # goal positions, world (m)
OPENED_FRACTION = 0.95  # success: opening >= 95 % of the travel while grasped
MIN_TRAVEL, MAX_TRAVEL = 0.05, 0.25  # m
MAX_HANDLE_OFFSET = 0.05  # m: largest half-width of handle_pos_range
MAX_FRICTION = 50.0  # N
MAX_STIFFNESS = 200.0  # N/m
MAX_DAMPING = 50.0  # N s/m

# task part of the observation, after the shared part (impedance_gym.observations.OBS)
DRAWER_OBS = {
    "handle_rel_pos": slice(39, 42),
    "handle_rel_axis": slice(42, 45),
    "pull_rel_axis": slice(45, 48),
    "drawer_opening": 48,
    "travel": 49,
    "grasped": 50,
}


def stall_opening(goal: float, friction: float, stiffness: float, kp: float = 150.0) -> float:
    """Where a drawer pulled by a stationary goal ``goal`` m out (from rest at 0) stops (m, >= 0).

    Static model of the arm's spring K_P in series with the drawer: the drawer moves while the pull
    K_P (d - x) exceeds Coulomb friction plus the soft-close spring, F_friction + k x; it stalls at the
    lower edge of the static band, x = (K_P d - F_friction) / (K_P + k). (The hand leads the drawer by the
    grip's give, F / 3,000 N/m, at most 5 mm at 15 N: the measured x sits that much short; inertia can carry
    the drawer a little into the band, up to (K_P d + F_friction) / (K_P + k).)
    """
    return max(0.0, (kp * goal - friction) / (kp + stiffness))


class DrawerPullTask(Task):
    """Grasp a drawer handle and pull the drawer out with a Baxter arm under fixed-stiffness impedance control.

    ## Description
    A 7-DOF Baxter arm (torque-controlled, peak torques 50/15 N m) faces a cabinet with one drawer on a
    horizontal slide. The drawer (2 kg) opens toward the robot along world -x; pulling it out
    ``travel`` (0.20 m) is resisted by three properties the arm cannot know: Coulomb friction of the slide
    (the joint's friction loss, ``friction`` N), a soft-close spring pulling it shut (``stiffness`` N/m,
    at rest when shut) and viscous damping (``damping`` N s/m), each sampled per reset and reported in
    ``info`` (``env_friction``, ``env_stiffness``, ``env_damping``), never in the observation. The handle's
    position is offset per reset (``handle_pos_range``); the observation gives where it is.

    Every physics step (1 ms) applies the task-space impedance law with K_P = 150 N/m, K_D = 22.5, M_d = 1
    on all six axes (:mod:`impedance_gym.controller`); the policy moves the desired pose x_d (kept within
    0.10 m of the hand: the goal can pull with at most ~15 N) and commands the grasp. A goal held at a
    fixed ``d`` along the slide stalls the drawer where the pull meets the resistance,
    ``K_P (d - x) = F_friction + k x`` (the lower edge of friction's static band,
    :func:`stall_opening`), so a stationary goal at the nominal open position ``d = travel`` falls short
    whenever ``F_friction + k x > K_P (d - x)`` near the end: at 0.95 travel, for any friction above
    ``0.05 K_P travel - 0.95 k travel`` (0.55 N at the defaults' k = 5 N/m). (A goal that arrives fast
    carries the drawer a few mm past that edge into the band: the ``stationary-goal`` script, whose x_d
    comes at 0.2 m/s, stops 2-5 mm further and still succeeds at 1 N.) A moving goal that leads the hand
    further while it rests (``policies.drawer``) pulls harder until the drawer slides.

    Grasping is idealised (shared with the other grasping tasks, see ``impedance_gym.simulation.WeldGrasp``):
    the scene holds an inactive weld equality ``grasp`` between the hand and the handle's grip body
    ``handle_grip``. With the grasp command (the last action element) > 0 the weld engages, at the current
    relative pose, as soon as the probe tip (site ``ee``) is within 1 cm of the grasp site ``handle`` (the
    handle bar's centre) and the hand's z axis within 0.25 rad of the site's z axis (world
    (0.707, 0, -0.707): into the drawer and 45 degrees down, the gripper takes the bar from above; held
    horizontally, Baxter's wrist w1 sits on its joint limit); with the command <= 0 it releases. Nothing
    collides: the drawer moves only through the weld. As in KnobTurn-v0 the grip hangs on the drawer by three
    3,000 N/m slide springs (the pads' give, needed for a stable closed loop: see ``assets/knob_turn.xml``).

    Nominal geometry (world, m): handle grasp point (0.74, 0, 0.80) with the drawer shut, pulled to
    (0.54, 0, 0.80) at 0.20 m; the hand's ready pose is 0.61 m in front of the mount, 0.87 m high. The
    goal offset bounds what any policy can pull with (~15 N): with the default spring the drawer cannot be
    opened above about 13 N of friction (the ``moving-goal`` script succeeds up to 12 N).

    ## Action Space
    {action space}

    ## Observation Space
    ``Box(-inf, inf, (51,), float64)``, all measured (noisy if ``joint_noise_std``/``ft_noise_std``); the
    handle's pose is what a robot knows of the scene (e.g. from vision), the opening what it sees of the
    drawer:

    | index | content | unit / frame |
    |---|---|---|
    {shared observation rows}
    | 39-41 | handle grasp point (current) relative to the hand | m, hand frame |
    | 42-44 | handle approach axis (the grasp site's z axis) | unit vector, hand frame |
    | 45-47 | pull direction (the slide's opening direction) | unit vector, hand frame |
    | 48 | drawer opening (0 = shut) | m |
    | 49 | travel to open (``travel``) | m |
    | 50 | grasped (weld on) | 0 or 1 |

    ## Rewards
    ``dense`` (default): the shared potential-based form (``impedance_gym.env.InteractionEnv._dense_reward``),
    ``reward = (Phi_t - Phi_t-1) + 10 success - ctrl`` with ``Phi = reach`` before the grasp
    (``tolerance(|tip - handle|, (0, 5 mm), margin 0.2 m)``) and ``Phi = 2 + 4 open`` while grasped
    (``open`` = opening / (0.95 travel), clipped to [0, 1]); ``ctrl = 0.1 min(1, max(0, max_torque_ratio -
    0.9))``. The terms are in ``info["reward_shaping"]``, ``["reward_success"]``, ``["reward_ctrl"]``,
    ``["reward_potential"]``. ``sparse``: 1 on the success step, else 0.
    {safety costs}

    ## Success (``info["is_success"]``)
    The drawer is open at least 95 % of ``travel`` while the hand holds the handle (``info["grasped"]``), at
    the end of an env step. The episode terminates on success. ``info`` also reports ``drawer_opening``
    (m), ``drawer_max_opening`` (m, the largest at any physics step), ``slide_force`` (N: spring + damper,
    positive when it resists opening; static ``k x``), ``slide_friction`` (N: the slide's friction force,
    positive when it resists opening, at most ``env_friction`` in magnitude), ``drawer_resistance`` (N: their
    sum, what the hand must pull with along the slide), ``handle_pos`` (the grasp point now),
    ``handle_offset`` (the sampled offset of the shut handle from its nominal position), ``pull_axis`` and
    ``travel``.

    ## Starting State
    Arm at a ready posture (hand 0.61 m in front of the mount, 0.87 m high, pointing down) plus
    U(-0.02, 0.02) rad per joint, at rest; x_d = the hand's pose; drawer shut (opening 0), hand open.
    Friction, damping, stiffness (in that order) and the handle offset sampled from the kwargs.

    ## Episode End
    Terminated on success, or as a failure once the contact force exceeds ``max_force`` (50 N by default;
    ``info["force_limit_exceeded"]``, no success bonus); truncated after 400 steps (8 s at 50 Hz, the
    registered ``max_episode_steps``),
    or at once if the physics becomes unstable (NaN/Inf or a MuJoCo bad-qacc warning), then with
    ``info["unstable"] = True`` and the last finite observation.

    ## Arguments
    Each of ``friction``, ``stiffness`` and ``damping`` is a float or a ``(low, high)`` pair sampled
    uniformly per reset.

    | kwarg | default | meaning |
    |---|---|---|
    | ``friction`` | (1.0, 6.0) | Coulomb friction of the slide (joint friction loss), N, in [0, 50] |
    | ``stiffness`` | 5.0 | soft-close spring pulling the drawer shut, N/m, in [0, 200] |
    | ``damping`` | 2.0 | viscous damping of the slide, N s/m, in [0, 50] |
    | ``travel`` | 0.2 | how far to pull the drawer out, m, in [0.05, 0.25] (the slide's end stop) |
    | ``handle_pos_range`` | (0.02, 0.02, 0.02) | half-widths (m, <= 0.05) of the uniform offset of the cabinet |
    {common argument rows}

    ## Version History
    * v0: initial release.
    * Unversioned: the optional safety costs ``force_penalty`` and ``torque_penalty`` (0 by default, so v0's
      rewards are unchanged; the PPO baselines train with them), and ``safety_cost`` ("step" by default;
      "peak" charges each cost once per episode, for its peak).
    """

    scene_file = "drawer_pull.xml"
    task_box = TASK_BOX
    observation_size = 12
    grasp = GraspSpec("handle_grip", "handle")
    tracked_joints = ("drawer_slide",)  # running max of the opening
    progress = ProgressMetric("drawer_opening", "drawer opening", "cm", 100.0, episode_key="drawer_max_opening")
    track_abs_max = ("drawer_resistance",)
    property_ranges = {"friction": (1.0, 10.0), "stiffness": (0.0, 20.0)}

    def __init__(
        self,
        friction: float | tuple[float, float] = (1.0, 6.0),
        stiffness: float | tuple[float, float] = 5.0,
        damping: float | tuple[float, float] = 2.0,
        travel: float = 0.2,
        handle_pos_range: tuple[float, float, float] = (0.02, 0.02, 0.02),
    ) -> None:
        self.friction_range = check_range("friction", friction, upper=MAX_FRICTION)
        self.stiffness_range = check_range("stiffness", stiffness, upper=MAX_STIFFNESS)
        self.damping_range = check_range("damping", damping, upper=MAX_DAMPING)
        self.travel = check_nonnegative("travel", travel, positive=True, upper=MAX_TRAVEL)
        if self.travel < MIN_TRAVEL:
            raise ValueError(f"travel must be in [{MIN_TRAVEL}, {MAX_TRAVEL}] m, got {travel!r}")
        self.handle_pos_range = check_vector("handle_pos_range", handle_pos_range, 3, upper=MAX_HANDLE_OFFSET)
        self.spring = SpringJoint("drawer_slide", self.stiffness_range, self.damping_range, (0.0, self.travel),
                                  frictionloss=self.friction_range, spring_ref=0.0)  # fmt: skip
        self.handle_closed = HANDLE_NOMINAL_POS.copy()
        self.handle_offset = np.zeros(3)
        self.pull_axis = PULL_AXIS.copy()

    def bind(self, sim) -> None:
        super().bind(sim)
        self.spring.bind(sim)
        self._cabinet = self.body_id("cabinet")
        self._handle = self.site_id("handle")

    # -- the hidden properties --------------------------------------------------------------------
    @property
    def env_stiffness(self) -> float:
        return self.spring.stiffness

    @property
    def env_friction(self) -> float:
        return float(self.spring.frictionloss)

    @property
    def env_damping(self) -> float:
        return float(self.spring.damping)

    # -- state ------------------------------------------------------------------------------------
    @property
    def drawer_opening(self) -> float:
        return self.spring.position(self.sim.data)

    @property
    def max_opening(self) -> float:
        """The largest opening seen at any physics step of the episode."""
        return self.tracked_max(0)

    @property
    def handle_pos(self) -> np.ndarray:
        """The handle's grasp point now (site ``handle``, world)."""
        return self.sim.data.site_xpos[self._handle].copy()

    @property
    def slide_force(self) -> float:
        """Spring + damper force of the slide, N, positive when it resists opening."""
        return self.spring.passive_torque(self.sim.data)

    @property
    def slide_friction(self) -> float:
        """The slide's friction-loss force, N, positive when it resists opening (|.| <= env_friction)."""
        d = self.sim.data
        rows = (d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF) & (
            d.efc_id[: d.nefc] == self.spring.dof)  # fmt: skip
        # efc_force is along the joint's positive direction (opening): the resistance is its negative
        return -float(d.efc_force[: d.nefc][rows].sum())

    def progress_target(self) -> float:
        return OPENED_FRACTION * self.travel

    def figure_series(self, trace: dict[str, np.ndarray]) -> dict[str, Any]:
        """Nothing extra: the demo figure's first row then shows |x_d - x_e| (mm), the moving goal's lead.

        (The shared figure draws a ``task_angle`` series in degrees, and ``axis_hand`` on the button's
        millimetre scale; the opening is neither.)
        """
        return {}

    # -- task hooks -------------------------------------------------------------------------------
    def initialize_episode(self, m: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict[str, Any]:
        self.spring.initialize(m, rng)  # draws stiffness, damping and friction, writes them and the range
        self.handle_offset = rng.uniform(-1.0, 1.0, 3) * self.handle_pos_range
        self.handle_closed = HANDLE_NOMINAL_POS + self.handle_offset
        m.body_pos[self._cabinet] = self.handle_closed
        return {"env_friction": self.env_friction, "env_damping": self.env_damping,
                "env_stiffness": self.env_stiffness, "handle_offset": self.handle_offset.copy()}  # fmt: skip

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        obs = np.zeros(self.observation_size)
        obs[0:3] = hand_rot.T @ (self.sim.data.site_xpos[self._handle] - hand_pos)
        obs[3:6] = hand_rot.T @ self.sim.data.site_xmat[self._handle][2::3]
        obs[6:9] = hand_rot.T @ self.pull_axis
        obs[9] = self.drawer_opening
        obs[10] = self.travel
        obs[11] = float(self.grasped)
        return obs

    def potential(self) -> float:
        """Phi = reach before the grasp; 2 + 4 open while grasped (open = opening / (0.95 travel))."""
        if self.grasped:
            return 2.0 + 4.0 * min(max(self.drawer_opening / (OPENED_FRACTION * self.travel), 0.0), 1.0)
        return tolerance(math.dist(self.tip, self.sim.data.site_xpos[self._handle]), (0.0, 0.005), 0.2)

    def evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        opening = self.drawer_opening
        success = self.grasped and opening >= OPENED_FRACTION * self.travel
        spring, friction = self.slide_force, self.slide_friction
        info = {
            "is_success": bool(success),
            "env_friction": self.env_friction,
            "env_stiffness": self.env_stiffness,
            "env_damping": self.env_damping,
            "drawer_opening": opening,
            "drawer_max_opening": self.max_opening,
            "slide_force": spring,
            "slide_friction": friction,
            "drawer_resistance": spring + friction,
            "handle_pos": self.handle_pos,
            "pull_axis": self.pull_axis.copy(),
            "travel": self.travel,
            "handle_offset": self.handle_offset.copy(),
        }
        return {}, info


REPORT_FRICTIONS = (0.25, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0)  # N: the report's friction sweep
REPORT_KWARGS = {"stiffness": 5.0, "damping": 2.0, "handle_pos_range": (0.0, 0.0, 0.0)}


def drawer_report(ctx) -> str:
    """The report section (``Experiment.report``): a friction sweep, stationary vs moving goal, with the
    static model's stall opening beside the stationary goal's measured final opening."""
    results, summary = ctx.sweep("DrawerPull-v0", "friction", REPORT_FRICTIONS, "drawer_friction",
                                 env_kwargs=dict(REPORT_KWARGS))  # fmt: skip
    travel, k = 0.2, REPORT_KWARGS["stiffness"]
    grouped = results.groupby(["friction", "policy"])
    means = grouped[["drawer_opening", "drawer_max_opening", "drawer_resistance_max"]].mean().reset_index()
    summary = summary.merge(means, on=["friction", "policy"], how="left")
    summary["opening_cm"] = 100.0 * summary["drawer_opening"]
    summary["resistance_max"] = summary["drawer_resistance_max"]
    lines = [
        "\n## DrawerPull-v0: pulling a drawer against unknown Coulomb friction\n",
        f"Friction swept over {', '.join(f'{f:g}' for f in REPORT_FRICTIONS)} N (soft-close spring k = {k:g} N/m, "
        f"damping {REPORT_KWARGS['damping']:g} N s/m, travel {100 * travel:g} cm, success at 95 % of it while "
        f"grasped), {ctx.episodes} seeds each, no force limit. The stationary goal sits at the nominal open "
        "position d = travel; the moving goal leads the hand along the slide by lambda and raises it while the "
        "drawer stalls.\n",
        ctx.table(summary, "friction", "N", {"opening_cm": "final opening (cm)",
                                             "resistance_max": "max resistance (N)"}),  # fmt: skip
        "\nStatic model of where the stationary goal stops, K_P (d - x) = F_friction + k x, i.e. "
        "x = (K_P d - F) / (K_P + k) (the lower edge of friction's static band; the upper edge is "
        "(K_P d + F) / (K_P + k)), beside the measured final opening (mean over seeds):\n",
        "| friction (N) | predicted stall x (cm) | band upper edge (cm) | measured x (cm) | measured - predicted "
        "(mm) |",
        "|---|---|---|---|---|",
    ]
    stationary = results[results["policy"] == "stationary-goal"]
    errors = []
    for f in REPORT_FRICTIONS:
        x = float(stationary[stationary["friction"] == f]["drawer_opening"].mean())
        pred = stall_opening(travel, f, k)
        upper = (150.0 * travel + f) / (150.0 + k)
        errors.append(x - pred)
        lines.append(f"| {f:g} | {100 * pred:.2f} | {100 * min(upper, travel):.2f} | {100 * x:.2f} | "
                     f"{1e3 * (x - pred):+.1f} |")  # fmt: skip
    moving = results[results["policy"] == "moving-goal"]
    failed = sorted({float(v) for v in moving[~moving["is_success"].astype(bool)]["friction"]})
    lines += [
        "",
        f"Disagreement with the static model: measured - predicted from {1e3 * min(errors):+.1f} to "
        f"{1e3 * max(errors):+.1f} mm. Above the lower edge: the stationary goal's x_d comes at the scripts' "
        "0.2 m/s, and the drawer's and the arm's momentum carries the drawer into the static band before friction "
        "holds it (a slow ramp stops at the lower edge, tests/test_drawer.py); below it: the hand leads the drawer "
        "by the grip's give (F / 3,000 N/m, up to 4 mm). The moving goal "
        + ("succeeds at every friction." if not failed else
           f"fails at {', '.join(f'{f:g}' for f in failed)} N: the env keeps x_d within 0.10 m of the hand, so no "
           "goal pulls with more than ~15 N, and the drawer then crawls too slowly to open within the episode."),
        "",
    ]
    return "\n".join(lines)


DrawerPullEnv = register_task(
    DrawerPullTask, env_id="DrawerPull-v0", max_episode_steps=400, policies="impedance_gym.policies.drawer",
    experiments=(Experiment("drawer", "DrawerPull-v0", "4.3.1", (4.0, 10.0), "N", "drawer_pull_demo.png",
                            kwargs={"handle_pos_range": (0.0, 0.0, 0.0)}, param="friction",
                            phases={2: "grasp approach", 3: "pull starts (grasped)"}, report=drawer_report),),
)  # fmt: skip
