"""The Baxter arm as the rest of the package sees it: asset files, joint names, torque limits, indices.

Numbers come from ``../shared/reference/baxter_arm_parameters.md`` (URDF kinematics and inertials,
peak torques of thesis Table 5.4); the MJCF is ``assets/baxter_arm.xml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

ARM_JOINTS: tuple[str, ...] = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
# Peak torques (N·m), thesis Table 5.4: 50 for the shoulder and elbow, 15 for the wrist.
TORQUE_LIMITS = np.array([50.0, 50.0, 50.0, 50.0, 15.0, 15.0, 15.0])
EE_SITE = "ee"  # probe tip: the controlled point; z axis = approach direction
FT_SITE = "ft_site"  # wrist force/torque sensor frame (hand body origin)
HAND_BODY = "hand"
# A bent-elbow "ready" posture, hand 0.61 m in front of the mount, 0.87 m high, pointing straight down.
# Among such planar postures it loads s1 least (gravity alone takes 73 % of its 50 N m: the real robot's
# s1 gravity-assist spring is not modelled).
READY_QPOS = np.array([0.0, -0.76, 0.0, 1.82, 0.0, 0.5108, 0.0])


def assets_dir() -> Path:
    """Directory holding the MJCF files, in an installed wheel or in a source checkout."""
    packaged = Path(__file__).resolve().parent / "assets"
    if packaged.is_dir():
        return packaged
    source = Path(__file__).resolve().parents[1] / "assets"
    if source.is_dir():
        return source
    raise FileNotFoundError(f"impedance_gym assets not found in {packaged} or {source}")


def asset_path(name: str) -> Path:
    path = assets_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"no asset named {name!r} in {assets_dir()}")
    return path


def load_model(name: str | Path = "baxter_arm.xml") -> mujoco.MjModel:
    """Compile a scene: a file name in the package's assets, or a path to a scene anywhere.

    ``<include file="baxter_arm.xml"/>`` resolves to the packaged arm wherever the scene lives (the arm
    is handed to MuJoCo's virtual file system), so a task outside the package needs only its own scene.
    """
    path = Path(name)
    if not path.is_absolute():
        path = asset_path(str(name))
    if not path.is_file():
        raise FileNotFoundError(f"no scene file {path}")
    arm = asset_path("baxter_arm.xml").read_bytes()
    return mujoco.MjModel.from_xml_path(str(path), assets={"baxter_arm.xml": arm})


@dataclass(frozen=True)
class ArmIndices:
    """Where the arm lives inside a compiled model (so no other module indexes raw arrays by guesswork)."""

    qpos: np.ndarray  # (7,) qpos addresses of the arm joints
    dof: np.ndarray  # (7,) dof addresses
    actuator: np.ndarray  # (7,) actuator ids, in ARM_JOINTS order
    ee_site: int
    ft_site: int
    hand_body: int
    ft_force_adr: int  # sensordata address of the 3-D force sensor
    ft_torque_adr: int

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ArmIndices:
        jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
        aids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in ARM_JOINTS]
        if min(jids) < 0 or min(aids) < 0:
            raise ValueError(f"model lacks one of the arm joints/actuators {ARM_JOINTS}")
        dof = np.array([model.jnt_dofadr[j] for j in jids])
        if not np.array_equal(dof, np.arange(7)):
            # The controller slices J[:, :7] and M[:7, :7]; the arm must own the first seven dofs.
            raise ValueError(f"the arm joints must be the first 7 dofs of the model, got {dof}")
        f_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")
        t_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")
        return cls(
            qpos=np.array([model.jnt_qposadr[j] for j in jids]),
            dof=dof,
            actuator=np.array(aids),
            ee_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, EE_SITE),
            ft_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, FT_SITE),
            hand_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, HAND_BODY),
            ft_force_adr=int(model.sensor_adr[f_id]),
            ft_torque_adr=int(model.sensor_adr[t_id]),
        )


class DataViews:
    """Mixin: cache numpy views into one MjData (each MjData attribute access costs ~0.3 us on a hot path).

    Subclasses implement ``_make_views(data) -> tuple``; ``views(data)`` returns the cached tuple, rebuilt
    when a different MjData is passed. Copies and pickles drop the cache (copied views would be detached
    arrays) and rebuild it on first use.
    """

    _bound: mujoco.MjData | None = None
    _views: tuple = ()

    def _make_views(self, data: mujoco.MjData) -> tuple:
        raise NotImplementedError

    def bind(self, data: mujoco.MjData) -> tuple:
        self._views = self._make_views(data)
        self._bound = data
        return self._views

    def views(self, data: mujoco.MjData) -> tuple:
        return self._views if data is self._bound else self.bind(data)

    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop("_bound", None)
        state.pop("_views", None)
        return state
