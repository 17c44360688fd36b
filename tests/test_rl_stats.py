"""The rliable statistics of the baselines (baselines/rl_stats.py) and issue 9's target verdicts
(baselines/summarize_runs.py), against hand-computed answers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rliable", reason="the baselines' statistics need the [rl] extra (rliable): pip install '.[rl]'")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "baselines"))

import rl_stats  # noqa: E402
import summarize_runs  # noqa: E402


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 scores pooled: sorted 0..7, the middle half is 2..5, IQM = 3.5; identical rows: a zero-width interval
    scores = {"a": np.arange(8, dtype=float).reshape(2, 4), "b": np.full((3, 4), 0.25)}
    est = rl_stats.interval_estimates(scores, reps=200)
    assert est["a"]["iqm"][0] == pytest.approx(3.5)
    assert est["a"]["mean"][0] == pytest.approx(3.5)
    assert est["b"]["iqm"] == pytest.approx((0.25, 0.25, 0.25))
    low, high = est["a"]["iqm"][1:]
    assert low < 3.5 < high


def test_probability_of_improvement():
    better = np.full((3, 2), 1.0)
    worse = np.array([[0.0, 0.5], [0.2, 0.1], [0.0, 0.0]])
    poi = rl_stats.probability_of_improvement({"x": better, "y": worse}, [("x", "y"), ("y", "x")], reps=200)
    assert poi[("x", "y")][0] == pytest.approx(1.0) and poi[("y", "x")][0] == pytest.approx(0.0)
    tie = rl_stats.probability_of_improvement({"x": better, "y": better}, [("x", "y")], reps=200)
    assert tie[("x", "y")][0] == pytest.approx(0.5)  # ties count one half


def test_intervals_are_reproducible_and_leave_numpys_global_rng_alone():
    """rliable 1.2 resamples with NumPy's global RNG whatever random_state it is given: the same seed gives the
    same intervals (it did not: the committed tables changed from run to run), another seed other ones, and the
    caller's global RNG stream is where it was."""
    rng = np.random.default_rng(0)
    scores = {"a": rng.uniform(size=(3, 10)), "b": rng.uniform(size=(3, 10))}
    np.random.seed(123)  # noqa: NPY002 (the legacy global RNG is what rliable uses)
    expected_next = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    first = rl_stats.interval_estimates(scores, reps=200)
    assert np.random.random() == expected_next  # noqa: NPY002 (the global stream is untouched)
    assert rl_stats.interval_estimates(scores, reps=200) == first
    assert rl_stats.interval_estimates(scores, seed=1, reps=200)["a"]["iqm"][1:] != first["a"]["iqm"][1:]
    pairs = [("a", "b")]
    assert (rl_stats.probability_of_improvement(scores, pairs, reps=200)
            == rl_stats.probability_of_improvement(scores, pairs, reps=200))


def _row(policy, mode, seed, k, success, force, torque):
    return {"env": "ButtonPress-v0", "action_mode": mode, "seed": seed, "policy": policy, "stiffness": k,
            "episodes": 20, "success_rate": success, "mean_peak_force": force, "max_peak_force": force,
            "max_torque_ratio": torque, "mean_time_to_success": 1.0, "mean_progress": 1.0, "grasp_rate": None}


def test_targets_against_the_script():
    held = [_row("moving-goal", "goal_delta", None, 200.0, 1.0, 3.7, 1.03),
            _row("ppo", "goal_delta", 0, 200.0, 0.95, 7.3, 1.2),  # within 2 x 3.7 and 1.2 x 1.03
            _row("ppo", "goal_delta", 1, 200.0, 0.85, 7.5, 1.3)]  # fails all three
    rows = summarize_runs.target_rows(held)
    assert [r["all_ok"] for r in rows] == [True, False]
    assert rows[0]["peak_force_bound"] == pytest.approx(7.4) and rows[0]["torque_ratio_bound"] == pytest.approx(1.236)
    assert (rows[1]["success_ok"], rows[1]["force_ok"], rows[1]["torque_ok"]) == (False, False, False)
    text = summarize_runs.targets_markdown(rows)
    assert "1 of 2 seeds meet every target" in text and "**85%** / **7.50** / **1.300**" in text


def test_mode_comparison_ranks_the_modes():
    held = [_row("moving-goal", "goal_delta", None, k, 1.0, 4.0, 1.0) for k in (50.0, 200.0)]
    for seed in range(3):
        for k in (50.0, 200.0):
            held.append(_row("ppo", "goal_delta", seed, k, 1.0, 4.0, 1.0))
            held.append(_row("ppo", "goal_absolute", seed, k, 0.1 * seed, 8.0, 2.0))
    result, text = summarize_runs.mode_comparison(held, seeds=[0, 1, 2], reps=200)
    est = result["ButtonPress-v0"]["estimates"]
    assert est["success"]["goal_delta"]["iqm"][0] == pytest.approx(1.0)
    assert est["peak force / script"]["goal_absolute"]["iqm"][0] == pytest.approx(2.0)
    assert est["torque ratio / script"]["goal_absolute"]["iqm"][0] == pytest.approx(2.0)
    assert result["ButtonPress-v0"]["probability_of_improvement"]["goal_delta>goal_absolute"][0] == pytest.approx(1.0)
    assert "| all three | goal_delta | 3 |" in text
