"""Paste regenerated result tables into ``baselines/README.md`` in place.

Every markdown table of the sources (``results/summary.md``, ``results/ablation/ablation.md``) is matched to the
README's tables by its caption (the bold line before it, up to its first ``:`` — "**ButtonPress-v0 / goal_delta**"
of "**ButtonPress-v0 / goal_delta: 7 of 10 seeds meet every target**", so a changed count still matches) and its
header row; every README table that matches is replaced by the source's (caption line included). A source table
with no match in the README is an error, as is a caption that matches two differently-headed source tables, so a
renamed table never leaves a stale copy behind silently. ``tests/test_results_current.py`` then checks that every
line of the sources is in the README.

    python baselines/sync_readme_tables.py [--readme baselines/README.md] [SOURCE.md ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCES = (HERE / "results" / "summary.md", HERE / "results" / "ablation" / "ablation.md")


def _key(caption: str | None) -> str | None:
    """A caption's matching key: the bold text up to its first ':' (None for an uncaptioned table)."""
    if caption is None:
        return None
    return caption.split(":", 1)[0].rstrip("*").strip()


def tables(lines: list[str]) -> list[tuple[int, int, int | None]]:
    """(first, end, caption index or None) of every markdown table in ``lines`` (end exclusive); the caption is
    the nearest non-empty line above the table when it starts with '**'."""
    out, i = [], 0
    while i < len(lines):
        if lines[i].startswith("|"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            k = i - 1
            while k >= 0 and not lines[k].strip():
                k -= 1
            out.append((i, j, k if k >= 0 and lines[k].startswith("**") else None))
            i = j
        else:
            i += 1
    return out


def sync(readme: str, source: str) -> tuple[str, int]:
    """``readme`` with every table of ``source`` pasted over its matching tables; and how many were replaced."""
    src, dst = source.splitlines(), readme.splitlines()
    wanted: dict[tuple[str | None, str], tuple[str | None, list[str]]] = {}
    for first, end, cap in tables(src):
        caption = src[cap] if cap is not None else None
        key = (_key(caption), src[first])
        if key in wanted and wanted[key] != (caption, src[first:end]):
            raise SystemExit(f"two tables of the source share the caption and header {key}")
        wanted[key] = (caption, src[first:end])
    found = dict.fromkeys(wanted, 0)
    for first, end, cap in reversed(tables(dst)):  # from the bottom, so earlier indices stay valid
        key = (_key(dst[cap]) if cap is not None else None, dst[first])
        if key not in wanted:
            continue
        caption, body = wanted[key]
        dst[first:end] = body
        if cap is not None and caption is not None:
            dst[cap] = caption
        found[key] += 1
    missing = [k for k, n in found.items() if n == 0]
    if missing:
        raise SystemExit(f"the README has no table for {len(missing)} source tables, e.g. {missing[0]}: "
                         "paste it once where it belongs, then run this again")
    return "\n".join(dst) + ("\n" if readme.endswith("\n") else ""), sum(found.values())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--readme", default=str(HERE / "README.md"))
    p.add_argument("sources", nargs="*", default=[str(s) for s in SOURCES])
    args = p.parse_args(argv)
    readme = Path(args.readme)
    text = readme.read_text()
    for source in args.sources:
        text, n = sync(text, Path(source).read_text())
        print(f"{source}: {n} tables replaced")
    readme.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
