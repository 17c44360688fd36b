"""Gymnasium's own video wrapper (``gymnasium.wrappers.RecordVideo``) on an env, with the ``[render]`` extra.

RecordVideo writes through moviepy; the ``[render]`` extra (part of ``[dev]``) installs it, so a missing moviepy
fails here instead of being skipped. Only a machine without a GL back-end skips.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from support import gl_unavailable

from impedance_gym.policies import make_policy

W, H, STEPS = 64, 48, 12  # small frames, a short episode: software GL stays quick

_NO_GL = gl_unavailable()


@pytest.mark.skipif(_NO_GL is not None, reason=_NO_GL or "")
def test_record_video_writes_the_episode(tmp_path):
    try:
        import moviepy  # noqa: F401
    except ImportError as exc:  # not a skip: the [render] extra promises it
        pytest.fail(f"moviepy is missing although the [render] extra should install it: {exc}")
    import imageio.v2 as imageio

    env = gym.make("ButtonPress-v0", render_mode="rgb_array", width=W, height=H, max_episode_steps=STEPS)
    folder = tmp_path / "videos"
    env = gym.wrappers.RecordVideo(env, str(folder), episode_trigger=lambda episode: True, name_prefix="button")
    policy = make_policy("moving-goal", env)
    obs, info = env.reset(seed=0)
    steps = 0
    truncated = terminated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        steps += 1
    assert len(env.recorded_frames) == STEPS + 1  # the reset frame and one per step, held by the wrapper
    env.close()  # writes the recording
    assert truncated and steps == STEPS
    videos = sorted(folder.glob("button-episode-0.mp4"))
    assert len(videos) == 1, sorted(p.name for p in folder.iterdir())
    with imageio.get_reader(videos[0]) as reader:
        frames = [np.asarray(frame)[..., :3] for frame in reader]
        fps = reader.get_meta_data()["fps"]
    # moviepy (seen with 2.1.2) may encode one frame fewer than it is given: its iter_frames writes
    # int(duration * fps) frames, and the duration, a float sum of 13 x 1/50 s, times 50 is 12.999...
    assert len(frames) in (STEPS, STEPS + 1)
    assert frames[0].shape == (H, W, 3)
    assert fps == env.metadata["render_fps"] == 50
    assert frames[-1].std() > 5  # the scene, not a blank frame
