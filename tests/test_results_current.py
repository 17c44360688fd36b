"""The baselines README shows the committed result tables as they are: every table row and heading of
``baselines/results/summary.md`` (written by ``summarize_runs.py``) and ``results/ablation/ablation.md``
(``ablation_table.py``) appears in ``baselines/README.md``, and every validation table the stopping rule wrote
names a reported model that is committed. Regenerate the tables, then paste them, when the results change."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"


@pytest.mark.parametrize("table", ["results/summary.md", "results/ablation/ablation.md"])
def test_the_readme_shows_the_committed_tables(table):
    readme = set((BASELINES / "README.md").read_text().splitlines())
    lines = [line for line in (BASELINES / table).read_text().splitlines()
             if line.startswith("|") or line.startswith("**")]
    assert lines, f"{table} has no tables"
    stale = [line for line in lines if line not in readme]
    assert not stale, f"baselines/README.md lacks {len(stale)} lines of {table}, e.g. {stale[:2]}"


def test_every_selected_model_is_the_committed_one():
    """A run's validation rows mark one selected step; the committed model folder records the same step."""
    tables = sorted((BASELINES / "results" / "validation").glob("*_*.csv"))
    assert tables, "no validation tables (baselines/select_all.sh)"
    checked = 0
    for table in tables:
        with open(table, newline="") as fh:
            rows = list(csv.DictReader(fh))
        if "selected" not in rows[0]:
            continue
        for run in sorted({r["run"] for r in rows}):
            steps = {int(r["step"]) for r in rows if r["run"] == run and r["selected"] == "True"}
            assert len(steps) == 1, f"{table.name}: {run} has {len(steps)} selected steps"
            record = BASELINES / "models" / run / "selected.json"
            assert record.is_file(), f"{run}: no committed selected.json (baselines/export_models.py)"
            assert json.loads(record.read_text())["step"] == steps.pop()
            checked += 1
    assert checked, "no validation table records a selection"


def test_sync_readme_tables_pastes_by_caption_and_header():
    """baselines/sync_readme_tables.py replaces a stale table whose caption's count changed, keeps the prose and
    other tables, and refuses a source table the README lacks."""
    import sys

    sys.path.insert(0, str(BASELINES))
    from sync_readme_tables import sync

    readme = ("# R\n\ntext\n\n**Task / mode: 1 of 3 seeds meet every target**\n\n| run | k = 1 |\n|---|---|\n"
              "| seed 0 | 0% |\n\nmore text\n\n| other | x |\n|---|---|\n| a | 1 |\n")
    source = "**Task / mode: 3 of 3 seeds meet every target**\n\n| run | k = 1 |\n|---|---|\n| seed 0 | 100% |\n"
    out, n = sync(readme, source)
    assert n == 1
    assert "**Task / mode: 3 of 3 seeds meet every target**" in out and "| seed 0 | 100% |" in out
    assert "| seed 0 | 0% |" not in out and "1 of 3" not in out
    assert "more text" in out and "| a | 1 |" in out and out.endswith("\n")
    assert sync(out, source) == (out, 1)  # idempotent
    with pytest.raises(SystemExit, match="no table"):
        sync(readme, "**Other task**\n\n| run | k = 1 |\n|---|---|\n| seed 0 | 1 |\n")
