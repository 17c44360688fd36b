"""Episode videos: record_episode (mp4 / gif, early end, frame layout), the chart panel and ``impedance-gym render``."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("imageio_ffmpeg", reason="the render extra (imageio, imageio-ffmpeg) is not installed")
pytest.importorskip("matplotlib", reason="matplotlib (cli extra) is not installed")

import imageio.v2 as imageio  # noqa: E402
from support import gl_unavailable  # noqa: E402

from impedance_gym.cli import main  # noqa: E402
from impedance_gym.evaluation.episodes import InvalidConfigError  # noqa: E402
from impedance_gym.evaluation.video import ForceChart, record_episode  # noqa: E402

W, H = 160, 120  # small camera frames keep the software-GL rendering quick


_NO_GL = gl_unavailable()
needs_gl = pytest.mark.skipif(_NO_GL is not None, reason=_NO_GL or "")
CAPPED = {"max_episode_steps": 30, "button_pos_range": [0.0, 0.0, 0.0]}


def _read(path) -> list[np.ndarray]:
    with imageio.get_reader(path) as reader:
        return [np.asarray(f)[..., :3] for f in reader]


@needs_gl
def test_mp4_frames_are_camera_plus_chart(tmp_path):
    out = tmp_path / "button.mp4"
    res = record_episode("ButtonPress-v0", "moving-goal", out, seed=0, env_kwargs=CAPPED, width=W, height=H)
    assert out.is_file() and out.stat().st_size > 5_000
    assert res["steps"] == 30 and not res["success"]  # truncated by the cap, before the press
    assert res["frames"] == 31  # reset + one per step
    assert res["frame_shape"] == (H, 2 * W, 3)
    assert res["fps"] == 50 and res["video_duration"] == pytest.approx(31 / 50)
    frames = _read(out)
    assert len(frames) == res["frames"]
    assert frames[0].shape == (H, 2 * W, 3)
    last = frames[-1].astype(float)
    camera, chart = last[:, :W], last[:, W:]
    assert camera.std() > 10 and len(np.unique(frames[-1][:, :W].reshape(-1, 3), axis=0)) > 50  # the scene
    assert chart.mean() > 180 and chart.std() > 10  # a mostly white panel with axes, text and lines


@needs_gl
def test_gif_with_frame_skipping(tmp_path):
    out = tmp_path / "button.gif"
    res = record_episode("ButtonPress-v0", "moving-goal", out, env_kwargs={"max_episode_steps": 30}, width=W,
                         height=H, camera="side", every=3)  # fmt: skip
    assert out.is_file() and out.stat().st_size > 5_000
    assert res["frames"] == 11  # reset + steps 3, 6, ..., 30
    assert res["fps"] == pytest.approx(50 / 3)  # real-time playback by default
    frames = _read(out)
    assert len(frames) == 11 and frames[0].shape == (H, 2 * W, 3)
    assert frames[-1].std() > 10


@needs_gl
def test_episode_that_ends_early_on_success_writes_its_last_step(tmp_path):
    out = tmp_path / "full.mp4"
    res = record_episode("ButtonPress-v0", "moving-goal", out, env_kwargs={"button_pos_range": [0, 0, 0]},
                         width=W, height=H, every=25, fps=10)  # fmt: skip
    assert res["success"] and res["steps"] < 300  # terminated on success before the 300-step limit
    assert res["frames"] == 1 + res["steps"] // 25 + (res["steps"] % 25 != 0)  # the success step is the last frame
    assert res["peak_force"] > 0.5
    assert len(_read(out)) == res["frames"]


@needs_gl
def test_cli_render(tmp_path, capsys):
    out = tmp_path / "sub" / "cli.mp4"
    code = main(["render", "ButtonPress-v0", "--policy", "stationary-goal", "--out", str(out), "--seed", "1",
                 "--env-kwargs", '{"max_episode_steps": 10, "stiffness": 300}', "--width", str(W), "--height",
                 str(H), "--every", "2", "--fps", "20"])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert str(out) in text and "6 frames" in text and "wall time" in text
    assert len(_read(out)) == 6


@needs_gl
def test_cli_render_800x600(tmp_path, capsys):
    out = tmp_path / "big.mp4"
    code = main(["render", "ButtonPress-v0", "--out", str(out), "--env-kwargs", '{"max_episode_steps": 2}',
                 "--width", "800", "--height", "600"])  # fmt: skip
    assert code == 0
    assert "3 frames (1600x600)" in capsys.readouterr().out  # camera 800x600 + chart of the same size
    assert _read(out)[0].shape == (600, 1600, 3)


@needs_gl
def test_knob_video_uses_the_knob_closeup_camera(tmp_path):
    import gymnasium as gym

    def first_frame(**kwargs) -> np.ndarray:
        out = tmp_path / f"knob{len(kwargs)}.gif"
        record_episode("KnobTurn-v0", "moving-goal", out, seed=0, env_kwargs={"max_episode_steps": 1, **kwargs},
                       width=W, height=H)  # fmt: skip
        return _read(out)[0][:, :W].astype(float)

    def camera_frame(camera: str) -> np.ndarray:
        env = gym.make("KnobTurn-v0", render_mode="rgb_array", width=W, height=H, camera_name=camera)
        env.reset(seed=0)
        frame = env.render().astype(float)
        env.close()
        return frame

    closeup, overview = camera_frame("knob_closeup"), camera_frame("overview")
    default = first_frame()
    assert np.abs(default - closeup).mean() < np.abs(default - overview).mean() / 3
    chosen = first_frame(camera_name="overview")  # the user's camera wins
    assert np.abs(chosen - overview).mean() < np.abs(chosen - closeup).mean() / 3


@pytest.mark.parametrize(
    "extra",
    [
        ["--env-kwargs", '{"stiffness": -5}'],  # the env's ValueError
        ["--env-kwargs", "{not json"],
        ["--env-kwargs", "[1, 2]"],
        ["--width", "5000"],  # beyond the 4096 px limit
        ["--height", "0"],
        ["--camera", "nope"],
        ["--every", "0"],
        ["--fps", "0"],
        ["--out", "video.avi"],
    ],
)
def test_cli_render_bad_arguments_exit_2(tmp_path, capsys, extra):
    args = ["render", "ButtonPress-v0", "--out", str(tmp_path / "x.mp4"), *extra]
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "impedance-gym render: error" in err
    if extra[0] in ("--width", "--height"):
        assert f"{extra[0]} must be 1 to 4096 pixels" in err  # the flag, not the env kwarg
    assert not (tmp_path / "x.mp4").exists()


def test_record_episode_rejects_bad_options(tmp_path):
    with pytest.raises(InvalidConfigError, match=r"\.mp4 or \.gif"):
        record_episode("ButtonPress-v0", "moving-goal", tmp_path / "x.webm")
    with pytest.raises(InvalidConfigError, match="every"):
        record_episode("ButtonPress-v0", "moving-goal", tmp_path / "x.mp4", every=0)
    with pytest.raises(InvalidConfigError, match="render_mode"):
        record_episode("ButtonPress-v0", "moving-goal", tmp_path / "x.mp4", env_kwargs={"render_mode": "human"})
    with pytest.raises(InvalidConfigError, match="unknown environment"):
        record_episode("Nope-v0", "moving-goal", tmp_path / "x.mp4")


def test_force_chart_panel_draws_and_grows():
    chart = ForceChart(200, 150, t_max=1.0, progress=("travel (mm)", 5.0))
    t = np.linspace(0.0, 3.0, 151)  # outgrows the time axis and the force axis
    blank = chart.render(t[:1], [np.zeros(1), np.zeros(1)])
    panel = chart.render(t, [20 * np.sin(t) ** 2, np.minimum(t, 5.0)], "t=3.00s")
    assert panel.shape == (150, 200, 3) and panel.dtype == np.uint8
    assert chart.t_max >= 3.0 and chart.ylim[0] >= 20 * np.sin(t).max() ** 2 * 0.99
    red = (panel[..., 0] > 150) & (panel[..., 1] < 100) & (panel[..., 2] < 100)
    assert red.sum() > 50 and (blank != panel).any()
