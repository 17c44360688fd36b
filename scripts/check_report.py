"""The thesis report cannot go stale: regenerate its reduced twin and compare it with the committed one.

    python scripts/check_report.py            # CI: regenerate into a temp folder, compare, exit 1 on a difference
    python scripts/check_report.py --update   # after a behaviour change: rewrite reports/thesis_check

``reports/thesis_check/`` is the full report's reduced twin: every section of ``impedance-gym report``, the same
code and seeds, 1 episode per table row (``REDUCED_EPISODES``; recorded in its ``report.md``). Any change
of behaviour (physics, controller, policies, success tests, tables) changes it, so CI fails until both
reports are regenerated (``impedance-gym report --out reports/thesis`` for the full one). Compared: the text of
``report.md`` and every ``summary.csv`` (numbers within their last printed digit or 1e-6 relative: another CPU
moves the floats at ~1e-14, up to 1e-8 in a summed column), and the values of every ``results.parquet`` (1e-6
relative, 1e-9 absolute; figures are regenerated too, but neither compared nor kept: their bytes depend on the
matplotlib/freetype build).
"""

from __future__ import annotations

import argparse
import difflib
import re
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


NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
# floating point of another CPU (the same wheels of MuJoCo, numba and numpy) moves results at ~1e-14 relative;
# a change of behaviour moves them far more. Numbers in text are equal within their last printed digit (or
# ATOL / RTOL); parquet values within RTOL / ATOL.
RTOL, ATOL = 1e-6, 1e-9


def _last_digit(token: str) -> float:
    """One unit of the last printed digit of a number as written ("1.13" -> 0.01, "1.08e-14" -> 1e-16)."""
    mantissa, _, exponent = token.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (-decimals + (int(exponent) if exponent else 0))


def same_text(a: str, b: str) -> bool:
    """``a`` and ``b`` line by line, the same but for numbers that agree within their printed precision."""
    lines_a, lines_b = a.splitlines(), b.splitlines()
    if len(lines_a) != len(lines_b):
        return False
    for x, y in zip(lines_a, lines_b, strict=True):
        if x == y:
            continue
        if NUMBER.split(x) != NUMBER.split(y):
            return False
        for u, v in zip(NUMBER.findall(x), NUMBER.findall(y), strict=True):
            fu, fv = float(u), float(v)
            tol = max(ATOL, RTOL * max(abs(fu), abs(fv)), 1.0001 * max(_last_digit(u), _last_digit(v)))
            if abs(fu - fv) > tol:
                return False
    return True


def differences(new: Path, committed: Path) -> list[str]:
    """Human-readable differences between a regenerated check report and the committed one."""
    import pandas as pd

    problems: list[str] = []
    old_md, new_md = committed / "report.md", new / "report.md"
    if not old_md.is_file():
        return [f"{old_md.relative_to(ROOT)} is missing: run scripts/check_report.py --update"]
    if not same_text(old_md.read_text(), new_md.read_text()):
        diff = difflib.unified_diff(old_md.read_text().splitlines(), new_md.read_text().splitlines(),
                                    "committed/report.md", "regenerated/report.md", lineterm="", n=1)  # fmt: skip
        problems.append("report.md differs:\n" + "\n".join(list(diff)[:80]))
    for path in sorted(new.glob("runs/*/summary.csv")):
        old = committed / path.relative_to(new)
        if not old.is_file() or not same_text(old.read_text(), path.read_text()):
            problems.append(f"{old.relative_to(ROOT)} differs or is missing")
    for path in sorted(new.glob("runs/*/results.parquet")):
        old = committed / path.relative_to(new)
        if not old.is_file():
            problems.append(f"{old.relative_to(ROOT)} is missing")
            continue
        a, b = pd.read_parquet(old), pd.read_parquet(path)
        try:
            pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True), check_dtype=False,
                                          check_exact=False, rtol=RTOL, atol=ATOL)  # fmt: skip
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
