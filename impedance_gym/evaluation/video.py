"""Record one scripted episode to a video (mp4 via imageio-ffmpeg, or gif), with a live force chart beside it.

Each written frame is the offscreen camera image (``render_mode="rgb_array"``) with a strip chart panel of the
same size on its right: the measured contact force magnitude ``||info["ee_wrench"][:3]||`` (N) and, below it,
the task's progress (its :class:`impedance_gym.tasks.base.ProgressMetric`, with the success target dashed), both
from reset up to the frame's time. The chart is one reused matplotlib figure on an Agg canvas; its axes are
drawn once (again only when a limit has to grow) and the lines are blitted onto that background per frame.

Needs the ``render`` extra (imageio, imageio-ffmpeg) and matplotlib (``cli`` extra).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from impedance_gym.evaluation.episodes import InvalidConfigError, make_env_and_policy
from impedance_gym.registration import task_entry

VIDEO_SUFFIXES = (".mp4", ".gif")


def _progress_spec(env) -> tuple[str, str, float, float | None] | None:
    """(info key, label, scale to display units, target in display units or None) of the task's progress."""
    task = env.unwrapped.task
    metric = task.progress
    if metric is None:
        return None
    target = task.progress_target()
    shown = None if target is None else metric.scale * target
    return metric.key, f"{metric.label} ({metric.unit})", metric.scale, shown


def _progress_value(info: dict[str, Any], key: str, scale: float) -> float:
    try:
        return float(info[key]) * scale
    except (KeyError, TypeError, ValueError):
        return math.nan


class ForceChart:
    """A live strip chart panel (``height`` x ``width`` RGB) of contact force and task progress over time.

    ``t_max`` is the initial time axis (s); every axis limit doubles when a value outgrows it.
    """

    def __init__(self, width: int, height: int, t_max: float, progress: tuple[str, float | None] | None = None):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.width, self.height = int(width), int(height)
        dpi = 100
        self.fig = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi, facecolor="white")
        self.canvas = FigureCanvasAgg(self.fig)
        fs = float(np.clip(self.height / 36.0, 5.0, 10.0))
        rows = 2 if progress else 1
        self.axes = [self.fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
        self.fig.subplots_adjust(left=0.17, right=0.96, top=0.86, bottom=0.17 if rows == 1 else 0.14,
                                 hspace=0.35)  # fmt: skip
        labels = ["|force| (N)"] + ([progress[0]] if progress else [])
        colors = ["tab:red", "tab:blue"]
        self.lines = []
        self.ylim = [1.0, 1.0]
        for ax, label, color in zip(self.axes, labels, colors, strict=False):
            ax.set_ylabel(label, fontsize=fs)
            ax.tick_params(labelsize=fs * 0.85, length=2, pad=1)
            ax.grid(True, alpha=0.3)
            (line,) = ax.plot([], [], color=color, lw=1.4, animated=True)
            self.lines.append(line)
        self.axes[-1].set_xlabel("time (s)", fontsize=fs)
        if progress and progress[1] is not None:
            self.axes[1].axhline(progress[1], color="tab:green", ls="--", lw=1.0)
            self.ylim[1] = 1.15 * abs(progress[1]) or 1.0
        self.status = self.fig.text(0.02, 0.975, "", fontsize=fs, va="top", ha="left", animated=True,
                                    family="monospace")  # fmt: skip
        self.t_max = max(float(t_max), 1e-3)
        self._background = None
        self._apply_limits()

    def _apply_limits(self) -> None:
        for i, ax in enumerate(self.axes):
            ax.set_xlim(0.0, self.t_max)
            ax.set_ylim(0.0 if i == 0 else min(0.0, -0.05 * self.ylim[i]), self.ylim[i])
        self.canvas.draw()  # the static part (axes, ticks, labels, target line); animated artists are left out
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _grow(self, t: np.ndarray, series: list[np.ndarray]) -> None:
        grow = False
        if t.size and t[-1] > self.t_max:
            while t[-1] > self.t_max:
                self.t_max *= 2.0
            grow = True
        for i, y in enumerate(series):
            finite = y[np.isfinite(y)]
            peak = float(np.max(np.abs(finite))) if finite.size else 0.0
            if peak > self.ylim[i]:
                while peak > self.ylim[i]:
                    self.ylim[i] *= 2.0
                grow = True
        if grow:
            self._apply_limits()

    def render(self, t: np.ndarray, series: list[np.ndarray], status: str = "") -> np.ndarray:
        """The panel as an (height, width, 3) uint8 array with the series drawn up to ``t[-1]``."""
        series = series[: len(self.lines)]
        self._grow(t, series)
        self.canvas.restore_region(self._background)
        for ax, line, y in zip(self.axes, self.lines, series, strict=False):
            line.set_data(t, y)
            ax.draw_artist(line)
        self.status.set_text(status)
        self.fig.draw_artist(self.status)
        self.canvas.blit(self.fig.bbox)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def _pad_even(frame: np.ndarray) -> np.ndarray:
    """Pad with white to even height and width (what libx264's yuv420p needs)."""
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), constant_values=255)


def _open_writer(out: Path, fps: float):
    import imageio.v2 as imageio

    if out.suffix.lower() == ".gif":
        return imageio.get_writer(out, mode="I", duration=1000.0 / fps, loop=0)
    return imageio.get_writer(out, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                              macro_block_size=1, pixelformat="yuv420p")  # fmt: skip


def record_episode(
    env_id: str,
    policy_name: str,
    out: str | Path,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    width: int | None = None,
    height: int | None = None,
    camera: str | None = None,
    every: int = 1,
    fps: float | None = None,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Run one episode of the scripted policy and write it to ``out`` (``.mp4`` or ``.gif``).

    ``width``/``height``/``camera`` are the env's render arguments (each side up to 4096 px; ``None``: the value in
    ``env_kwargs``, else 480x360, the task's ``video_camera`` or "overview"). A frame is written after reset,
    every ``every`` env steps and at the last step (so an episode that ends early on success still shows its
    end). ``fps`` defaults to the env's ``render_fps / every`` (real-time playback; 50 with ``every=1``).
    ``max_steps`` caps the episode (same as ``{"max_episode_steps": N}`` in ``env_kwargs``).

    Bad ids, kwargs, render arguments, ``every``, ``fps`` or suffix raise :class:`InvalidConfigError`.
    Returns ``path``, ``frames``, ``frame_shape`` (h, w, 3 of each written frame: camera + chart, side by side),
    ``fps``, ``steps``, ``sim_time`` (s), ``video_duration`` (s), ``success``, ``peak_force`` (N) and
    ``wall_time`` (s).
    """
    start = time.perf_counter()
    out = Path(out)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise InvalidConfigError(f"output must end in {' or '.join(VIDEO_SUFFIXES)}, got {str(out)!r}")
    if not isinstance(every, (int, np.integer)) or isinstance(every, bool) or every < 1:
        raise InvalidConfigError(f"every must be a positive integer, got {every!r}")
    if fps is not None and not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise InvalidConfigError(f"fps must be a positive number, got {fps!r}")
    kwargs = dict(env_kwargs or {})
    if kwargs.get("render_mode", "rgb_array") != "rgb_array":
        raise InvalidConfigError(f"a video needs render_mode='rgb_array', got {kwargs['render_mode']!r}")
    kwargs["render_mode"] = "rgb_array"
    for key, value in (("width", width), ("height", height), ("camera", camera)):
        if value is not None:
            kwargs[key] = value
    if not {"camera", "camera_name", "camera_id"} & kwargs.keys():
        try:
            video_camera = task_entry(env_id).task_class.video_camera
        except ValueError:  # not an impedance-gym id: make_env_and_policy below says so
            video_camera = None
        if video_camera is not None:
            kwargs["camera"] = video_camera
    if max_steps is not None:
        kwargs["max_episode_steps"] = int(max_steps)
    import imageio.v2  # noqa: F401  (fail before the env is made if the render extra is missing)

    env, policy = make_env_and_policy(env_id, policy_name, kwargs)
    writer = None
    frames = steps = 0
    try:
        if hasattr(policy, "reset"):
            policy.reset()
        obs, info = env.reset(seed=seed)
        dt = float(env.unwrapped.dt)
        render_fps = float(env.metadata.get("render_fps", round(1.0 / dt)))
        fps = float(fps) if fps is not None else render_fps / every
        limit = getattr(env.spec, "max_episode_steps", None) if env.spec is not None else None
        t0 = float(info.get("time", 0.0))
        progress = _progress_spec(env)
        first = env.render()
        h, w = first.shape[:2]
        chart = ForceChart(w, h, (limit or 100) * dt, None if progress is None else (progress[1], progress[3]))
        times, forces, prog = [0.0], [0.0], []
        if progress is not None:
            prog.append(_progress_value(info, progress[0], progress[2]))
        out.parent.mkdir(parents=True, exist_ok=True)
        writer = _open_writer(out, fps)
        success = False
        peak = 0.0

        def write(frame: np.ndarray) -> None:
            nonlocal frames
            status = f"t={times[-1]:5.2f}s |F|={forces[-1]:5.2f}N peak={peak:5.2f}N" + ("  SUCCESS" if success else "")
            panel = chart.render(np.asarray(times), [np.asarray(forces), np.asarray(prog)], status)
            writer.append_data(_pad_even(np.hstack([frame, panel])))
            frames += 1

        write(first)
        while True:
            action = policy(obs, info)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            wrench = info.get("ee_wrench")
            force = float(np.linalg.norm(np.asarray(wrench, dtype=float)[:3])) if wrench is not None else math.nan
            times.append(round(float(info.get("time", t0 + steps * dt)) - t0, 9))
            forces.append(force)
            if math.isfinite(force):
                peak = max(peak, force)
            if progress is not None:
                prog.append(_progress_value(info, progress[0], progress[2]))
            success = success or bool(info.get("is_success", False))
            done = terminated or truncated
            if steps % every == 0 or done:
                write(env.render())
            if done:
                break
        shape = (*_pad_even(np.zeros((h, 2 * w, 1))).shape[:2], 3)
    except BaseException:
        if writer is not None:
            writer.close()
            writer = None
            out.unlink(missing_ok=True)  # no half-written video
        raise
    finally:
        if writer is not None:
            writer.close()
        env.close()
    return {
        "path": str(out),
        "frames": frames,
        "frame_shape": shape,
        "fps": fps,
        "steps": steps,
        "sim_time": times[-1],
        "video_duration": frames / fps,
        "success": success,
        "peak_force": peak,
        "wall_time": time.perf_counter() - start,
    }
