"""The thesis report cannot go stale: regenerate its reduced twin and compare it with the committed one.

    python scripts/check_report.py            # CI: regenerate into a temp folder, compare, exit 1 on a difference
    python scripts/check_report.py --update   # after a behaviour change: rewrite reports/thesis_check

``reports/thesis_check/`` is the full report's reduced twin: every section of ``impedance-gym report``, the same
code and seeds, 1 episode per table row (``REDUCED_EPISODES``; recorded in its ``report.md``). Any change
of behaviour (physics, controller, policies, success tests, tables) changes it, so CI fails until both
reports are regenerated (``impedance-gym report --out reports/thesis`` for the full one). Compared: the text of
``report.md`` and every ``summary.csv``, and the values of every ``results.parquet`` (figures are regenerated
too, but neither compared nor kept: their bytes depend on the matplotlib/freetype build).
"""

from __future__ import annotations

import argparse
import difflib
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECK_DIR = ROOT / "reports" / "thesis_check"
REDUCED_EPISODES = 1


def regenerate(out: Path, workers: int) -> None:
    from impedance_gym.evaluation.report import build_report

    build_report(out, episodes=REDUCED_EPISODES, workers=workers, progress=False)


def differences(new: Path, committed: Path) -> list[str]:
    """Human-readable differences between a regenerated check report and the committed one."""
    import pandas as pd

    problems: list[str] = []
    old_md, new_md = committed / "report.md", new / "report.md"
    if not old_md.is_file():
        return [f"{old_md.relative_to(ROOT)} is missing: run scripts/check_report.py --update"]
    if old_md.read_text() != new_md.read_text():
        diff = difflib.unified_diff(old_md.read_text().splitlines(), new_md.read_text().splitlines(),
                                    "committed/report.md", "regenerated/report.md", lineterm="", n=1)  # fmt: skip
        problems.append("report.md differs:\n" + "\n".join(list(diff)[:80]))
    for path in sorted(new.glob("runs/*/summary.csv")):
        old = committed / path.relative_to(new)
        if not old.is_file() or old.read_text() != path.read_text():
            problems.append(f"{old.relative_to(ROOT)} differs or is missing")
    for path in sorted(new.glob("runs/*/results.parquet")):
        old = committed / path.relative_to(new)
        if not old.is_file():
            problems.append(f"{old.relative_to(ROOT)} is missing")
            continue
        a, b = pd.read_parquet(old), pd.read_parquet(path)
        try:
            pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True), check_dtype=False,
                                          check_exact=False, rtol=1e-9, atol=1e-12)  # fmt: skip
        except AssertionError as exc:
            problems.append(f"{old.relative_to(ROOT)}: values differ ({str(exc).splitlines()[0]})")
    return problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--update", action="store_true", help="rewrite reports/thesis_check from the current code")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "thesis_check"
        regenerate(out, args.workers)
        # journals and locks are scratch; figures are not compared (see the module docstring): not committed
        for junk in [*out.glob("runs/*/journal.jsonl"), *out.glob("runs/*/.sweep.lock"), *out.rglob("*.png")]:
            junk.unlink()
        if args.update:
            shutil.rmtree(CHECK_DIR, ignore_errors=True)
            shutil.copytree(out, CHECK_DIR)
            print(f"wrote {CHECK_DIR.relative_to(ROOT)}")
            return 0
        problems = differences(out, CHECK_DIR)
    if problems:
        print("the committed report is stale (regenerate it: scripts/check_report.py --update and "
              "impedance-gym report --out reports/thesis):\n" + "\n\n".join(problems), file=sys.stderr)
        return 1
    print(f"report check: {CHECK_DIR.relative_to(ROOT)} matches the code")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
