"""Rendering for the interaction envs: offscreen frames (``rgb_array``, ``depth_array``), a window (``human``).

One :class:`EnvRenderer` per env; it makes no GL context until the first :meth:`EnvRenderer.render`.

* ``rgb_array``: an ``(height, width, 3)`` ``uint8`` image from :class:`mujoco.Renderer`.
* ``depth_array``: an ``(height, width)`` ``float32`` image of metric depth: the distance in metres from the
  camera plane along the viewing axis, as :class:`mujoco.Renderer` returns it. Pixels that see nothing read
  the far clipping plane, ``model.vis.map.zfar * model.stat.extent``; nothing closer than the near plane
  ``model.vis.map.znear * model.stat.extent`` is drawn. (Gymnasium's ``MujocoEnv`` returns the raw OpenGL
  depth buffer in [0, 1] instead.)
* ``human``: a native window, Gymnasium's ``WindowViewer`` (the one ``MujocoEnv`` opens: mouse to move the
  camera, Tab to switch cameras, Space to pause, H to hide the menu), ``width`` x ``height`` pixels. The env
  draws it after every ``reset`` and ``step``. It needs a display (on a headless machine: Xvfb, e.g.
  ``xvfb-run -a python ...``) and Gymnasium's viewer dependencies (``imageio``, ``packaging``: the ``render``
  extra); without a display the env's constructor raises ``RuntimeError`` saying so.

The camera is ``camera_name`` (alias ``camera``) or ``camera_id`` (-1: MuJoCo's free camera, placed to see
the whole model), default ``"overview"``. Every scene has ``"overview"`` (id 0) and ``"side"`` (id 1); KnobTurn
also ``"knob_closeup"`` (the knob and the gripper from the side, moving with the knob). The offscreen buffer
(``model.vis.global_.offwidth`` / ``offheight``) is enlarged to ``width`` x ``height`` when the frame is bigger,
up to :data:`MAX_FRAME_SIZE`.
Shadows and reflections are off (software GL renders several times faster without them).
"""

from __future__ import annotations

import warnings
from typing import Any

import mujoco
import numpy as np

RENDER_MODES = ("human", "rgb_array", "depth_array")
OFFSCREEN_MODES = ("rgb_array", "depth_array")
DEFAULT_CAMERA = "overview"
MAX_FRAME_SIZE = 4096  # pixels per side; an 8-bit RGB frame of 4096 x 4096 is 48 MiB
_SCENE_FLAGS_OFF = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)


def _check_size(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= MAX_FRAME_SIZE:
        raise ValueError(f"{name} must be an integer in [1, {MAX_FRAME_SIZE}] (pixels), got {value!r}")
    return int(value)


def camera_names(model: mujoco.MjModel) -> tuple[str, ...]:
    return tuple(model.camera(i).name for i in range(model.ncam))


def resolve_camera(model: mujoco.MjModel, camera_name: Any = None, camera_id: Any = None, camera: Any = None) -> int:
    """The camera id (-1: free camera) for ``camera_name`` / its alias ``camera`` / ``camera_id``; at most one."""
    given = [(k, v) for k, v in (("camera", camera), ("camera_name", camera_name), ("camera_id", camera_id))
             if v is not None]  # fmt: skip
    if len(given) > 1:
        raise ValueError(f"give one of camera_name (alias camera) or camera_id, got {', '.join(k for k, _ in given)}")
    if not given:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, DEFAULT_CAMERA)  # -1 (free) if absent
    key, value = given[0]
    if key == "camera_id":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not -1 <= value < model.ncam:
            raise ValueError(f"camera_id must be an integer in [-1, {model.ncam - 1}] (-1: the free camera; "
                             f"{dict(enumerate(camera_names(model)))}), got {value!r}")  # fmt: skip
        return int(value)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, value) if isinstance(value, str) else -1
    if cam < 0:
        raise ValueError(f"{key} must be one of {camera_names(model)}, got {value!r}")
    return cam


def _window_viewer_class():
    try:
        from gymnasium.envs.mujoco.mujoco_rendering import WindowViewer
    except ImportError as exc:  # imageio / packaging / glfw: Gymnasium's viewer imports them
        raise ImportError(f"render_mode='human' uses Gymnasium's MuJoCo window, which needs {exc.name}: "
                          "pip install 'impedance-gym[render]'") from exc  # fmt: skip
    return WindowViewer


def require_display() -> None:
    """Raise ``RuntimeError`` with the reason if GLFW cannot open windows here (no display)."""
    import glfw

    errors = []
    with warnings.catch_warnings(record=True) as caught:  # pyGLFW reports GLFW errors as warnings by default
        warnings.simplefilter("always")
        try:
            ok = bool(glfw.init())
        except Exception as exc:  # noqa: BLE001 - glfw.ERROR_REPORTING='raise' makes init() raise instead
            ok = False
            errors.append(str(exc))
    if not ok:
        detail = "; ".join([str(w.message) for w in caught] + errors) or "glfw.init() failed"
        raise RuntimeError(
            f"render_mode='human' opens a window and needs a display, but GLFW cannot start here ({detail}). "
            "Set DISPLAY (on a headless machine run under Xvfb, e.g. `xvfb-run -a python ...`) or use "
            "render_mode='rgb_array'."
        )


class EnvRenderer:
    """Renders ``data`` of ``model`` in ``render_mode`` (None: :meth:`render` returns None); see the module doc."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        camera_name: str | None = None,
        camera_id: int | None = None,
        camera: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        self.model, self.data, self.render_mode = model, data, render_mode
        self.width, self.height = _check_size("width", width), _check_size("height", height)
        self.camera_id = resolve_camera(model, camera_name=camera_name, camera_id=camera_id, camera=camera)
        if render_mode in OFFSCREEN_MODES:  # mujoco.Renderer refuses frames larger than this buffer
            vis = model.vis.global_
            vis.offwidth, vis.offheight = max(vis.offwidth, self.width), max(vis.offheight, self.height)
        elif render_mode == "human":  # fail at construction, not at the first step
            _window_viewer_class()
            require_display()
        self._offscreen: mujoco.Renderer | None = None
        self._viewer = None

    def render(self) -> np.ndarray | None:
        """The frame (``rgb_array``, ``depth_array``); ``human``: draw the window, return None."""
        if self.render_mode is None:
            return None
        if self.render_mode == "human":
            if self._viewer is None:
                self._viewer = self._open_window()
            self._viewer.make_context_current()  # several envs' windows in one process
            self._viewer.render()
            return None
        if self._offscreen is None:
            self._offscreen = mujoco.Renderer(self.model, height=self.height, width=self.width)
            for flag in _SCENE_FLAGS_OFF:
                self._offscreen.scene.flags[flag] = 0
            if self.render_mode == "depth_array":
                self._offscreen.enable_depth_rendering()
        self._offscreen.update_scene(self.data, camera=self.camera_id)
        return self._offscreen.render()  # a new array each call

    def _open_window(self):
        viewer = _window_viewer_class()(self.model, self.data, self.width, self.height)
        for flag in _SCENE_FLAGS_OFF:
            viewer.scn.flags[flag] = 0
        if self.camera_id >= 0:
            viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            viewer.cam.fixedcamid = self.camera_id
        else:
            mujoco.mjv_defaultFreeCamera(self.model, viewer.cam)
        return viewer

    def close(self) -> None:
        """Free the GL context and close the window (idempotent). GLFW itself stays initialised: terminating
        it would close the windows of other envs in this process."""
        if self._offscreen is not None:
            self._offscreen.close()
            self._offscreen = None
        if self._viewer is not None:
            self._viewer.free()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_offscreen"] = state["_viewer"] = None  # GL contexts and windows do not pickle: a copy makes its own
        return state
