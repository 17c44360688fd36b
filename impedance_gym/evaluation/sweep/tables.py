"""The sweep's tables: results (one row per episode), the summary with Wilson intervals, the text table, files."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from impedance_gym.evaluation.sweep.grid import LEADING_COLUMNS, METRIC_COLUMNS, ParamSpec, _is_number
from impedance_gym.evaluation.sweep.journal import write_if_changed

RESULTS = "results.parquet"
SUMMARY = "summary.csv"
Z_95 = 1.959963984540054


def build_results(rows: Iterable[dict[str, Any]], param_names: Sequence[str]):
    """The results table, in plan order, with a fixed column order (task metrics after the common ones)."""
    import pandas as pd

    df = pd.DataFrame([{k: v for k, v in r.items() if k != "key"} for r in rows])
    for col in (*LEADING_COLUMNS, *param_names, *METRIC_COLUMNS, "error"):
        if col not in df.columns:
            df[col] = None
    fixed = [*LEADING_COLUMNS, *param_names, *METRIC_COLUMNS]
    task_cols = sorted(c for c in df.columns if c not in fixed and c != "error")
    df = df[[*fixed, *task_cols, "error"]]
    for col in ("time_to_success", "peak_force", "max_torque_ratio", "energy", "return", "env_stiffness"):
        df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    for col in task_cols:  # flags stay nullable booleans and numbers floats, with or without error rows
        present = df[col].dropna()
        if len(present) and all(isinstance(v, (bool, np.bool_)) for v in present):
            df[col] = df[col].astype("boolean")
        elif all(_is_number(v) for v in present):
            df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    for col in ("episode", "seed", "steps"):
        df[col] = pd.to_numeric(df[col], errors="coerce").astype("Int64")
    for col in ("is_success", "torque_saturated", "unstable"):
        df[col] = df[col].astype("boolean")
    df["error"] = df["error"].astype(object).where(df["error"].notna(), None)
    return df.reset_index(drop=True)


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default); (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize_sweep(results, param_names: Sequence[str]):
    """Per parameter point x policy (in table order): episodes, success rate and its Wilson 95 % interval,
    peak force (mean, max), max torque ratio, mean energy, mean time to success, errors."""
    import pandas as pd

    keys = [*param_names, "policy"]
    rows = []
    for group_key, g in results.groupby(keys, sort=False, dropna=False):
        group_key = group_key if isinstance(group_key, tuple) else (group_key,)
        ok = g[g["error"].isna()]
        n = len(ok)
        k = int(ok["is_success"].fillna(False).astype(bool).sum())
        low, high = wilson_interval(k, n)
        succ = ok[ok["is_success"].fillna(False).astype(bool)]
        rows.append({
            **dict(zip(keys, group_key, strict=True)), "episodes": n, "successes": k,
            "success_rate": k / n if n else math.nan, "ci_low": low if n else math.nan,
            "ci_high": high if n else math.nan,
            "mean_peak_force": ok["peak_force"].mean() if n else math.nan,
            "max_peak_force": ok["peak_force"].max() if n else math.nan,
            "max_torque_ratio": ok["max_torque_ratio"].max() if n else math.nan,
            "mean_energy": ok["energy"].mean() if n else math.nan,
            "mean_time_to_success": succ["time_to_success"].mean() if len(succ) else math.nan,
            "errors": int(len(g) - n),
        })  # fmt: skip
    return pd.DataFrame(rows, columns=[*keys, "episodes", "successes", "success_rate", "ci_low", "ci_high",
                                       "mean_peak_force", "max_peak_force", "max_torque_ratio", "mean_energy",
                                       "mean_time_to_success", "errors"])  # fmt: skip


def _cell(value: Any, spec: str = ".2f") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float):
        return format(value, spec) if spec else f"{value:g}"
    return str(value)


def format_summary(summary, param_names: Sequence[str]) -> str:
    """The summary as a fixed-width text table (what the CLI prints)."""
    headers = [*param_names, "policy", "episodes", "success rate [95% CI]", "peak force mean/max (N)",
               "max torque ratio", "energy (J)", "errors"]  # fmt: skip
    body = []
    for r in summary.to_dict("records"):
        rate = "-" if not r["episodes"] else (f"{100 * r['success_rate']:5.1f} % [{100 * r['ci_low']:.0f}, "
                                             f"{100 * r['ci_high']:.0f}]")  # fmt: skip
        body.append([*(_cell(r[p], "") for p in param_names), r["policy"], str(r["episodes"]), rate,
                     f"{_cell(r['mean_peak_force'])} / {_cell(r['max_peak_force'])}",
                     _cell(r["max_torque_ratio"], ".3f"), _cell(r["mean_energy"]), str(r["errors"])])  # fmt: skip
    widths = [max(len(h), *(len(row[i]) for row in body)) if body else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)),
             "  ".join("-" * w for w in widths)]  # fmt: skip
    lines += ["  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in body]
    return "\n".join(lines)


def check_table(rows: Iterable[dict[str, Any]], param_names: Sequence[str]) -> None:
    """Build and serialise (in memory) the tables of ``rows`` (one error row per point and policy will do):
    values that cannot share a parquet column fail here, before any episode, not after the last one."""
    import io

    from impedance_gym.evaluation.episodes import InvalidConfigError

    try:
        results = build_results(rows, param_names)
        results.to_parquet(io.BytesIO(), index=False)
        summarize_sweep(results, param_names).to_csv(io.StringIO(), index=False)
    except Exception as exc:  # noqa: BLE001 -- pyarrow's ArrowInvalid / ArrowTypeError, pandas' errors
        raise InvalidConfigError(f"the swept values do not fit one results table ({type(exc).__name__}: {exc}); "
                                 "give each --param one kind of value (numbers, true/false, or words and lists)"
                                 ) from None  # fmt: skip


def _same_table(path: Path, table) -> bool:
    """Does the parquet file at ``path`` hold ``table`` (same columns, same values, missing where it is
    missing)? Compared as Python objects, since the dtypes read back may differ from those written (text
    columns come back as pandas' string dtype). False if the file cannot be read."""
    import pandas as pd

    try:
        old = pd.read_parquet(path)
    except Exception:  # noqa: BLE001 -- missing, torn or foreign file: write it
        return False

    def plain(df):
        return df.astype(object).where(df.notna(), None).reset_index(drop=True)

    return list(old.columns) == list(table.columns) and len(old) == len(table) and plain(old).equals(plain(table))


def write_results_table(path: Path, results) -> bool:
    """``results`` as parquet at ``path``, written only if the bytes differ and the file does not already hold
    the same table (a pyarrow or pandas upgrade changes the file's metadata, not its results); returns whether
    it wrote."""
    import io

    buffer = io.BytesIO()
    results.to_parquet(buffer, index=False)
    data = buffer.getvalue()
    path = Path(path)
    if path.is_file() and (path.read_bytes() == data or _same_table(path, results)):
        return False
    return write_if_changed(path, data)


def write_outputs(out: Path, results, summary, params: Sequence[ParamSpec], plot: bool = True) -> dict[str, Path]:
    """results.parquet, summary.csv and (``plot``) success_vs_<param>.png, each written atomically and only
    if its content changed (a rerun with the same results leaves the files, and a git tree holding them, as
    they were; the figures carry no version or date metadata).

    A ``success_vs_*.png`` left in ``out`` by an earlier sweep over other parameters (or by this one, run
    again with ``plot=False``) is removed: every figure in the folder shows the tables beside it."""
    write_results_table(out / RESULTS, results)
    write_if_changed(out / SUMMARY, summary.to_csv(index=False, lineterminator="\n"))
    files = {"results": out / RESULTS, "summary": out / SUMMARY}
    if plot:
        from impedance_gym.evaluation.sweep_plots import success_plot

        for spec in params:
            files[f"plot_{spec.name}"] = success_plot(summary, params, spec, out / f"success_vs_{spec.name}.png")
    written = {path.name for path in files.values()}
    for stale in sorted(out.glob("success_vs_*.png")):
        if stale.name not in written:
            stale.unlink()
    return files
