"""The impedance-gym command line: evaluate (table / --json / --out / errors), demo, version."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from impedance_gym import __version__
from impedance_gym.cli import main
from impedance_gym.evaluation import EpisodeResult, evaluate, make_env_and_policy, run_episode

SUMMARY_KEYS = {"env_id", "policy", "episodes", "success_rate", "mean_peak_force", "max_torque_ratio"}


def run_json(capsys, *extra: str) -> dict:
    code = main(["evaluate", "ButtonPress-v0", "--episodes", "2", "--seed", "0", "--json", *extra])
    assert code == 0
    out = capsys.readouterr().out
    summary = json.loads(out)  # exactly one JSON document: anything else on stdout would fail here
    assert isinstance(summary, dict)
    assert SUMMARY_KEYS <= summary.keys()
    return summary


def test_evaluate_json_moving_goal_succeeds(capsys):
    summary = run_json(capsys, "--policy", "moving-goal")
    assert summary["env_id"] == "ButtonPress-v0"
    assert summary["policy"] == "moving-goal"
    assert summary["episodes"] == 2
    assert summary["success_rate"] == 1.0
    assert summary["mean_time_to_success"] > 0
    assert summary["mean_peak_force"] > 0


def test_evaluate_json_stationary_goal_fails_at_200(capsys):
    summary = run_json(capsys, "--policy", "stationary-goal", "--env-kwargs", '{"stiffness": 200}')
    assert summary["success_rate"] == 0.0
    assert summary["mean_time_to_success"] is None
    assert summary["env_kwargs"] == {"stiffness": 200}


def test_evaluate_table_and_out_file(capsys, tmp_path):
    out = tmp_path / "sub" / "eval.json"
    code = main(["evaluate", "ButtonPress-v0", "--policy", "moving-goal", "--episodes", "1", "--seed", "3",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "success rate" in text and "100.0 %" in text and "max torque ratio" in text
    data = json.loads(out.read_text())
    assert data["summary"]["episodes"] == 1 and data["summary"]["seed"] == 3
    (row,) = data["episodes"]
    assert row["seed"] == 3 and row["is_success"] is True
    assert {"steps", "time_to_success", "peak_force", "max_torque_ratio", "return", "env_stiffness"} <= row.keys()


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [('{"stiffness": -1}', "stiffness"), ("{not json", "JSON"), ("[1, 2]", "JSON object"),
     ('{"stifness": 1}', "stifness")],
)  # fmt: skip
def test_evaluate_bad_env_kwargs_exit_2(capsys, kwargs, needle):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "ButtonPress-v0", "--episodes", "1", "--env-kwargs", kwargs, "--json"])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert needle in captured.err and "Traceback" not in captured.err


def test_evaluate_unknown_env_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "NoSuchTask-v0", "--episodes", "1"])
    assert exc.value.code == 2
    assert "ButtonPress-v0" in capsys.readouterr().err  # lists the known ids


def test_run_episode_trace():
    env, policy = make_env_and_policy("ButtonPress-v0", "moving-goal", {"button_pos_range": [0, 0, 0]})
    try:
        result = run_episode(env, policy, seed=1, record=True)
    finally:
        env.close()
    assert isinstance(result, EpisodeResult) and result.is_success
    tr = result.trace
    n = result.steps
    assert tr["time"].shape == (n,) and np.all(np.diff(tr["time"]) > 0)
    assert tr["hand_pos"].shape == (n, 3) and tr["goal_pos"].shape == (n, 3)
    assert tr["ee_wrench"].shape == (n, 6) and tr["joint_torque"].shape == (n, 7)
    assert tr["max_torque_ratio"].shape == (n,) and tr["button_travel"].shape == (n,)
    assert set(np.unique(tr["phase"])) == {1, 2, 3}
    assert result.time_to_success == pytest.approx(tr["time"][-1])
    assert result.peak_force == pytest.approx(tr["peak_force"][-1])


def test_evaluate_seeds_are_consecutive():
    results, summary = evaluate("ButtonPress-v0", "stationary-goal", 2, seed=5, progress=False)
    assert [r.seed for r in results] == [5, 6]
    assert summary["episodes"] == 2 and summary["saturated_episodes"] >= 0


def test_demo_writes_figure_and_table(capsys, tmp_path):
    import matplotlib.image

    assert main(["demo", "--out", str(tmp_path), "--seed", "0"]) == 0
    text = capsys.readouterr().out
    assert "stationary-goal" in text and "moving-goal" in text
    assert "matches the thesis" in text
    png = tmp_path / "button_press_demo.png"
    assert str(png) in text
    assert png.stat().st_size > 10_000
    image = matplotlib.image.imread(png)
    assert image.ndim == 3 and image.shape[0] > 400 and image.shape[1] > 800
    assert image[..., :3].std() > 0.05  # not a blank canvas
    assert (image[..., :3].mean(axis=-1) < 0.5).mean() > 0.005  # some dark ink: lines, text


def test_version_console_module():
    proc = subprocess.run([sys.executable, "-m", "impedance_gym.cli", "version"], capture_output=True, text=True,
                          timeout=60, check=True)  # fmt: skip
    assert proc.stdout.strip() == f"impedance-gym {__version__}"


def test_no_command_is_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2


def test_demo_knob_task(tmp_path, capsys):
    from impedance_gym.cli import main

    assert main(["demo", "--task", "knob", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "KnobTurn-v0" in out and "matches the thesis" in out
    assert (tmp_path / "knob_turn_demo.png").stat().st_size > 10_000
