"""scripts/check_report.py notices a stale report: the committed reduced twin against altered copies of it."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("check_report", ROOT / "scripts" / "check_report.py")
check_report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(check_report)


def test_the_committed_twin_matches_itself_and_any_change_is_reported(tmp_path):
    committed = check_report.CHECK_DIR
    assert (committed / "report.md").is_file() and "1 seeded episodes" in (committed / "report.md").read_text()
    copy = tmp_path / "thesis_check"
    shutil.copytree(committed, copy)
    assert check_report.differences(copy, committed) == []

    text = (copy / "report.md").read_text()
    (copy / "report.md").write_text(text.replace("moving-goal", "moving-goal?", 1))
    parquet = sorted(copy.glob("runs/*/results.parquet"))[0]
    frame = pd.read_parquet(parquet)
    frame.loc[0, "peak_force"] = float(frame.loc[0, "peak_force"]) + 1e-3
    frame.to_parquet(parquet)
    summary = sorted(copy.glob("runs/*/summary.csv"))[0]
    summary.write_text(summary.read_text() + "\n")
    problems = check_report.differences(copy, committed)
    assert len(problems) == 3
    assert problems[0].startswith("report.md differs") and "moving-goal?" in problems[0]
    assert any("summary.csv" in p for p in problems) and any("values differ" in p for p in problems)


def test_numbers_agree_within_their_printed_precision_and_nothing_else_passes():
    same = check_report.same_text
    assert same("| 1 | moving-goal | 1.08e-14 | 1.13 |", "| 1 | moving-goal | 1.09e-14 | 1.13 |")  # another CPU
    assert same("k,0.123456789012345\n", "k,0.123456789012399\n")
    assert not same("a 1.13", "a 1.15") and not same("k,0.1234567", "k,0.1234999")
    assert not same("moving-goal 1", "moving-goal? 1") and not same("a\n", "a\n\n")
