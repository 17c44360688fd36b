"""What a task is: a small object composed into :class:`impedance_gym.env.InteractionEnv`.

A task (dm_control's shape) knows its scene and its part of the world; it never touches the controller:

* class attributes: ``scene_file`` (a file name in the package's ``assets/``, or an absolute path to a
  scene anywhere: its ``<include file="baxter_arm.xml"/>`` finds the packaged arm either way),
  ``task_box`` (world box for goal_absolute positions, also bounding x_d), ``grasp`` (a
  :class:`GraspSpec` or None), ``observation_size`` (its part of the observation, after the shared 39),
  ``tracked_joints`` (joints whose running maximum over every physics step the simulation records,
  :meth:`Task.tracked_max`), ``progress`` (a :class:`ProgressMetric`: what the demo, video, report and
  sweep show of it);
* ``__init__(**kwargs)``: the task's own kwargs, validated (ValueError naming the kwarg);
* :meth:`bind` (once, with the :class:`impedance_gym.simulation.Simulation`), :meth:`initialize_episode`
  (per reset: sample the hidden properties into the model, return their ``info``), :meth:`observation`,
  :meth:`potential` and :meth:`evaluate` (costs and ``info`` with ``is_success``).

Each task module registers itself with :func:`impedance_gym.registration.register_task`: its env id, its
scripted policies and its experiments (:class:`Experiment`). Adding a task is files only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import mujoco
import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from impedance_gym.simulation import Simulation

GRASP_POSITION_TOLERANCE = 0.01  # m
GRASP_ANGLE_TOLERANCE = 0.25  # rad


@dataclass(frozen=True)
class GraspSpec:
    """An idealised grasp of ``body`` at ``site`` (see :class:`impedance_gym.simulation.WeldGrasp`)."""

    body: str
    site: str
    position_tolerance: float = GRASP_POSITION_TOLERANCE
    angle_tolerance: float = GRASP_ANGLE_TOLERANCE


@dataclass(frozen=True)
class ProgressMetric:
    """A task's progress as shown by demo, video, report and sweep.

    ``key``: the per-step ``info`` entry (SI units); ``label`` and ``unit``: how it is shown, ``scale``
    converting the SI value into ``unit``; ``episode_key``: an ``info`` entry holding its episode maximum
    over every physics step (else the maximum over env steps is used); ``angle``: plotted as an angle.
    """

    key: str
    label: str
    unit: str
    scale: float = 1.0
    episode_key: str | None = None
    angle: bool = False


@dataclass(frozen=True)
class Experiment:
    """A thesis-style experiment the ``demo`` command runs: stationary vs moving goal, one episode each.

    ``name`` is what ``impedance-gym demo --task NAME`` takes; ``values`` are the values of ``param``
    (``unit``) it runs at; ``kwargs`` the fixed env kwargs; ``phases`` labels the policy phases in the
    figure. ``report``, if given, writes the experiment's section of ``impedance-gym report``: called with
    an :class:`impedance_gym.evaluation.report.ReportContext`, it returns Markdown.
    """

    name: str
    env_id: str
    section: str
    values: tuple[float, ...]
    unit: str
    figure: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    phases: dict[int, str] = field(default_factory=dict)
    param: str = "stiffness"
    report: Callable[[Any], str] | None = None


def sample(rng: np.random.Generator, value_range: tuple[float, float]) -> float:
    """A kwarg range sampled uniformly (a fixed value, and no draw, when low == high)."""
    low, high = value_range
    return float(rng.uniform(low, high)) if high > low else low


class SpringJoint:
    """A task's 1-dof spring joint: stiffness, damping and friction loss sampled per reset, and its range.

    The hidden properties most tasks randomise. Each of ``stiffness``, ``damping`` and ``frictionloss``
    is a ``(low, high)`` range (or a number: fixed; ``frictionloss=None`` leaves the scene's value);
    :meth:`initialize` draws them in that order (a fixed value draws nothing), writes them into the model
    and returns the stiffness.
    """

    def __init__(self, name: str, stiffness: tuple[float, float], damping: float | tuple[float, float],
                 joint_range: tuple[float, float], frictionloss: float | tuple[float, float] | None = None,
                 spring_ref: float | None = None) -> None:  # fmt: skip
        def as_range(v):
            return None if v is None else (tuple(v) if np.ndim(v) else (float(v), float(v)))

        self.name = name
        self.stiffness_range = as_range(stiffness)
        self.damping_range = as_range(damping)
        self.frictionloss_range = as_range(frictionloss)
        self.joint_range = joint_range
        self.spring_ref = spring_ref
        self.stiffness = self.stiffness_range[0]
        self.damping = self.damping_range[0]
        self.frictionloss = None if frictionloss is None else self.frictionloss_range[0]

    def bind(self, sim: Simulation) -> None:
        self.id, self.qadr, self.dof = sim.joint(self.name)

    def initialize(self, model: mujoco.MjModel, rng: np.random.Generator) -> float:
        self.stiffness = sample(rng, self.stiffness_range)
        self.damping = sample(rng, self.damping_range)
        if self.frictionloss_range is not None:
            self.frictionloss = sample(rng, self.frictionloss_range)
        model.jnt_stiffness[self.id] = self.stiffness
        if self.spring_ref is not None:
            model.qpos_spring[self.qadr] = self.spring_ref
        model.dof_damping[self.dof] = self.damping
        if self.frictionloss is not None:
            model.dof_frictionloss[self.dof] = self.frictionloss
        model.jnt_range[self.id] = self.joint_range
        return self.stiffness

    def position(self, data: mujoco.MjData) -> float:
        return float(data.qpos[self.qadr])

    def passive_torque(self, data: mujoco.MjData) -> float:
        """Spring + damper generalised force, positive when it resists a positive motion."""
        return -float(data.qfrc_spring[self.dof] + data.qfrc_damper[self.dof])


def moment_about_axis(wrench: np.ndarray, tip: np.ndarray, point: np.ndarray, axis: np.ndarray) -> float:
    """The moment (N m) of a wrench (force, moment about ``tip``) about the line through ``point`` along the
    unit ``axis``: ``axis . (m_tip + (tip - point) x f)``. Scalar math: ``np.cross`` costs ~5 us per env step."""
    fx, fy, fz, mx, my, mz = wrench.tolist()
    px, py, pz = point.tolist()
    tx, ty, tz = tip.tolist()
    ax, ay, az = axis.tolist()
    rx, ry, rz = tx - px, ty - py, tz - pz
    return ax * (mx + ry * fz - rz * fy) + ay * (my + rz * fx - rx * fz) + az * (mz + rx * fy - ry * fx)


class Task:
    """Base of every task (see the module docstring). Subclasses set the class attributes and hooks."""

    scene_file: ClassVar[str] = ""
    task_box: ClassVar[tuple[np.ndarray, np.ndarray]]
    grasp: ClassVar[GraspSpec | None] = None
    observation_size: ClassVar[int] = 0
    tracked_joints: ClassVar[tuple[str, ...]] = ()
    progress: ClassVar[ProgressMetric | None] = None
    # per-step info entries whose episode maximum of |value| the sweep also records (as <key>_max)
    track_abs_max: ClassVar[tuple[str, ...]] = ()
    # the hidden environment properties: kwarg -> a representative (low, high) range (for sweeps, the
    # suite-wide tests and the docs); they are reported in info under names starting with "env_"
    property_ranges: ClassVar[dict[str, tuple[float, float]]] = {}
    # the camera ``impedance-gym render`` uses unless told otherwise (None: the env's default, "overview")
    video_camera: ClassVar[str | None] = None

    sim: Simulation

    def bind(self, sim: Simulation) -> None:
        """Called once with the simulation: look up ids (joints, bodies, sites) in ``sim.model``."""
        self.sim = sim

    # -- what the env asks every reset / step -----------------------------------------------------
    def initialize_episode(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> dict:
        """Sample the hidden properties and the scene pose into the model; return their ``info`` entries."""
        raise NotImplementedError

    def observation(self, hand_pos: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
        """The task part of the observation, given the (measured) hand pose."""
        raise NotImplementedError

    def potential(self) -> float:
        """Phi of the dense reward: grows along the task's intended progress (approach, grasp/press, ...)."""
        raise NotImplementedError

    def evaluate(self) -> tuple[dict[str, float], dict[str, Any]]:
        """(cost terms >= 0 subtracted from the dense reward, task ``info`` holding ``is_success``)."""
        raise NotImplementedError

    def nominal_goal_rotation(self, ready_rotation: np.ndarray) -> np.ndarray:
        """goal_absolute's reference orientation (3x3): by default the ready hand orientation."""
        return ready_rotation.copy()

    def needed_force(self) -> float | None:
        """The contact force (N) the task needs at most, from its true (hidden) properties; the env's optional
        force penalty (``force_penalty``) charges force beyond it. None: the task does not state one."""
        return None

    def progress_target(self) -> float | None:
        """The value of ``progress.key`` (SI) the task needs for success, if there is one."""
        return None

    def figure_series(self, trace: dict[str, np.ndarray]) -> dict[str, Any]:
        """Extra series for the demo figure (see :func:`impedance_gym.evaluation.plots.thesis_figure`)."""
        if self.progress is None or self.progress.key not in trace:
            return {}
        target = self.progress_target()
        series: dict[str, Any] = {"task_angle": trace[self.progress.key]}
        if target is not None:
            series["task_angle_target"] = np.float64(target)
        return series

    # -- helpers ----------------------------------------------------------------------------------
    @property
    def grasped(self) -> bool:
        return self.sim.grasped

    @property
    def tip(self) -> np.ndarray:
        """The probe tip (site ``ee``) position, world."""
        return self.sim.hand_pos

    def tracked_max(self, index: int = 0) -> float:
        """The running maximum of ``tracked_joints[index]`` over every physics step of the episode."""
        return float(self.sim.qpos_max[index])

    def body_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_BODY, name)

    def site_id(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_SITE, name)

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.sim.model, kind, name)
        if i < 0:
            raise ValueError(f"{self.scene_file} has no {kind.name.split('_')[-1].lower()} {name!r}")
        return i
