"""The report (issue 12): one force-limit setting for tables and figures, one number format, the knob's axis
moment, progress per section, and outputs that a rerun on unchanged results leaves as they were."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from impedance_gym.evaluation import report
from impedance_gym.evaluation.demo import run_demo
from impedance_gym.evaluation.plots import MISSING, save_figure, sig3
from impedance_gym.evaluation.sweep.journal import write_if_changed


def _snapshot(folder):
    """bytes and modification time of every output (the journal and the lock are the sweep's own state)."""
    return {p.relative_to(folder): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name not in ("journal.jsonl", ".sweep.lock")}  # fmt: skip


# -- number format ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value, text", [
    (0.41234, "0.412"), (11.2374, "11.2"), (1600.0, "1600"), (1.0, "1.00"), (0.0, "0"), (9.996, "10.0"),
    (0.09, "0.0900"), (1e-4, "0.000100"), (123456.0, "1.23e+05"), (-0.01234, "-0.0123"),
    (None, MISSING), (math.nan, MISSING), (np.float64(2.5), "2.50"),
])  # fmt: skip
def test_numbers_have_three_significant_digits_and_a_dash_when_missing(value, text):
    assert sig3(value) == text


def test_table_cells_use_the_one_format():
    summary = pd.DataFrame([
        {"stiffness": 200.0, "policy": "moving-goal", "episodes": 5, "successes": 5, "success_rate": 1.0,
         "ci_low": 0.5655, "ci_high": 1.0, "mean_peak_force": 4.03612, "max_torque_ratio": 0.61111,
         "mean_time_to_success": math.nan},
    ])  # fmt: skip
    table = report._md_table(summary, "stiffness", "N/m", {"mean_time_to_success": "t (s)", "absent": "absent"})
    row = table.splitlines()[2]
    assert row == "| 200 | moving-goal | 1.00 (5/5) | 0.566–1.00 | 4.04 | 0.611 | — | — |"
    moment = report._md_table(summary.assign(m=13.34), "stiffness", "N/m", force=("m", "peak moment (N m)"))
    assert "peak moment (N m)" in moment and "mean peak force" not in moment and "| 13.3 |" in moment


# -- deterministic outputs ----------------------------------------------------------------------------------------
def test_write_if_changed_leaves_an_unchanged_file_alone(tmp_path):
    path = tmp_path / "a.csv"
    assert write_if_changed(path, "x,y\n1,2\n")
    before = path.stat().st_mtime_ns
    assert not write_if_changed(path, b"x,y\n1,2\n")
    assert path.stat().st_mtime_ns == before and path.read_text() == "x,y\n1,2\n"
    assert write_if_changed(path, "x,y\n1,3\n") and path.read_text() == "x,y\n1,3\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]  # no temporary file left


def test_figures_are_byte_identical_and_carry_no_version_metadata(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def draw(path):
        fig, ax = plt.subplots(figsize=(3, 2))
        ax.plot([0, 1, 2], [0.0, 1.0, 0.5], "o-", label="run")
        ax.legend()
        save_figure(fig, path, dpi=80)
        plt.close(fig)

    draw(tmp_path / "a.png")
    first = (tmp_path / "a.png").read_bytes()
    assert first.startswith(b"\x89PNG") and b"Matplotlib" not in first and b"Software" not in first
    monkeypatch.setattr(matplotlib, "__version__", "0.0.0-other")  # another matplotlib would write the same file
    draw(tmp_path / "b.png")
    assert (tmp_path / "b.png").read_bytes() == first
    mtime = (tmp_path / "a.png").stat().st_mtime_ns
    draw(tmp_path / "a.png")
    assert (tmp_path / "a.png").stat().st_mtime_ns == mtime  # same drawing: not rewritten


def test_a_rerun_of_the_report_changes_no_file_unless_the_results_change(tmp_path, capsys):
    """A one-episode knob section: the rerun resumes every row and rewrites nothing; a damaged output is
    rewritten to what the results give."""
    out = tmp_path / "report"
    md = report.build_report(out, episodes=1, workers=1, sections=["knob"])
    err = capsys.readouterr().err
    assert "report [1/1] knob" in err and "done" in err  # progress per section, on stderr
    first = _snapshot(out)
    assert {"report.md", "runs/knob_thesis/results.parquet", "runs/knob_thesis/summary.csv",
            "runs/knob_sweep/success_vs_stiffness.png"} <= {str(p) for p in first}  # fmt: skip
    text = md.read_text()
    assert "mean peak moment about the knob axis (N m)" in text and "mean peak force" not in text
    assert text.count("*Setting: no force limit (`max_force=None`)") == 1  # stated once for the experiment
    results = pd.read_parquet(out / "runs" / "knob_thesis" / "results.parquet")
    assert (results["knob_axis_moment_max"] > 10.0).all()  # 10 N m/rad turned beyond 1 rad

    report.build_report(out, episodes=1, workers=1, progress=False, sections=["knob"])
    assert capsys.readouterr().err == ""
    assert _snapshot(out) == first  # same bytes, not even rewritten

    summary = out / "runs" / "knob_sweep" / "summary.csv"
    summary.write_text("damaged\n")
    report.build_report(out, episodes=1, workers=1, progress=False, sections=["knob"])
    again = _snapshot(out)
    assert again[summary.relative_to(out)][0] == first[summary.relative_to(out)][0]
    assert {k: v for k, v in again.items() if k != summary.relative_to(out)} == {
        k: v for k, v in first.items() if k != summary.relative_to(out)}


def test_unknown_report_section_is_refused(tmp_path):
    from impedance_gym.evaluation.episodes import InvalidConfigError

    with pytest.raises(InvalidConfigError, match="knob"):
        report.build_report(tmp_path, sections=["nope"])


# -- one force-limit setting --------------------------------------------------------------------------------------
def test_the_reports_time_series_run_with_the_tables_force_limit(tmp_path):
    """The door demo's stationary run ends on the default 50 N limit; with the report's setting (no limit,
    as its tables) it runs to the time limit, and the figure's title says which limit it had."""
    assert report.REPORT_ENV_KWARGS == {"max_force": None}
    default, _, _ = run_demo(tmp_path / "default", 0, "door")
    same, _, png = run_demo(tmp_path / "report", 0, "door", env_kwargs=report.REPORT_ENV_KWARGS)
    by_policy = {r["policy"]: r for r in default}, {r["policy"]: r for r in same}
    assert by_policy[0]["stationary-goal"]["ended_by"] == "force limit"
    assert by_policy[0]["stationary-goal"]["max_force"] == 50.0
    assert by_policy[1]["stationary-goal"]["ended_by"] == "time limit"
    assert by_policy[1]["stationary-goal"]["max_force"] == math.inf
    assert by_policy[1]["moving-goal"]["ended_by"] == "success"
    assert png.is_file()


def test_the_door_arc_figure_runs_with_the_report_setting(tmp_path, monkeypatch):
    """door_arc.png's episodes have the door tables' kwargs: the report's setting, the nominal door pose."""
    import impedance_gym.evaluation.episodes as episodes

    seen, make = [], episodes.make_env_and_policy

    def recording(env_id, policy, kwargs=None):
        seen.append(dict(kwargs))
        return make(env_id, policy, kwargs)

    monkeypatch.setattr(episodes, "make_env_and_policy", recording)
    arc = report._door_arc_figure(tmp_path / "arc.png")
    assert seen == [{**report.DOOR_NOMINAL, **report.REPORT_ENV_KWARGS}] * 2
    assert arc["ended_by"] == {"stationary-goal": "time limit", "moving-goal": "success"}
    assert (tmp_path / "arc.png").is_file()


def test_results_table_is_rewritten_only_when_its_content_changes(tmp_path):
    from impedance_gym.evaluation.sweep.tables import write_results_table

    table = pd.DataFrame({"stiffness": [10.0, 12.0], "is_success": pd.array([True, False], dtype="boolean"),
                          "error": pd.Series([None, "RuntimeError: x"], dtype=object)})  # fmt: skip
    path = tmp_path / "results.parquet"
    assert write_results_table(path, table)
    assert not write_results_table(path, table)
    table.to_parquet(path, index=False, compression="gzip")  # other bytes (as another pyarrow writes), same table
    other_bytes = path.read_bytes()
    assert not write_results_table(path, table) and path.read_bytes() == other_bytes
    changed = table.assign(stiffness=[10.0, 13.0])
    assert write_results_table(path, changed)
    assert pd.read_parquet(path)["stiffness"].tolist() == [10.0, 13.0]
