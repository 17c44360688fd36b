"""Copy finished training runs' reported models into ``baselines/models/<ENV>_<MODE>_s<SEED>/`` for committing.

Each folder gets ``final_model.zip``: the run's reported model (``summarize_runs.reported_model``: the checkpoint
the validation stopping rule chose, recorded in the copied ``selected.json``, else the run's last model), with
the Adam optimiser's moment estimates reset to a fresh optimiser's, which halves the file and changes no action
(``predict`` never reads them); ``vecnormalize.pkl``, the observation statistics saved with that model; and the
run's ``run_config.json``, ``timing.json``, ``run.json``, ``warm_start.json``, ``progress.csv`` and
``eval/evaluations.npz`` (what it was trained with, how long it took, its learning curve: ``summarize_runs.py
--also-runs baselines/models`` rebuilds the tables without the run folders). ``evaluate_policy.py --model
baselines/models/<run>/final_model.zip`` then checks a claim in a minute without retraining. To continue
training, use the run's own checkpoints (they keep the optimiser).

Security: a model ``.zip`` and a ``.pkl`` are Python pickles; loading one runs code chosen by whoever wrote it.
Load only files from a trusted source (these are written by this script from your own runs).

    python baselines/export_models.py --runs baselines/runs --glob '*_s[0-9]' --out baselines/models
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
from pathlib import Path

SIDE_FILES = ("run_config.json", "timing.json", "run.json", "warm_start.json", "selected.json", "progress.csv",
              "eval/evaluations.npz")


def export_run(run: Path, dest: Path, last: bool = False) -> Path:
    """Write ``dest/final_model.zip`` (the reported model, or with ``last`` the run's last model; fresh optimiser
    state), its ``vecnormalize.pkl`` and the side files of ``run``; returns the model."""
    from evaluate_policy import VECNORMALIZE_FILE, vecnormalize_file
    from stable_baselines3 import PPO
    from summarize_runs import reported_model

    source = run / "final_model.zip" if last else reported_model(run)
    model = PPO.load(source, device="cpu")
    policy = model.policy
    policy.optimizer = policy.optimizer_class(policy.parameters(), lr=model.lr_schedule(1.0),
                                              **policy.optimizer_kwargs)  # fmt: skip
    dest.mkdir(parents=True, exist_ok=True)
    model.save(dest / "final_model.zip")
    stats = vecnormalize_file(str(source))
    if stats is not None:
        shutil.copyfile(stats, dest / VECNORMALIZE_FILE)
    for name in SIDE_FILES:
        if last and name == "selected.json":
            continue
        if (run / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(run / name, dest / name)
    return dest / "final_model.zip"


def finished(run: Path) -> bool:
    try:
        return json.loads((run / "run.json").read_text()).get("status") == "finished"
    except (OSError, ValueError):
        return False


def main(argv: list[str] | None = None) -> list[Path]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", default="baselines/runs", help="folder of train_ppo.py --out directories")
    p.add_argument("--glob", default="*", help="which run directories (glob under --runs)")
    p.add_argument("--out", default="baselines/models", help="destination folder")
    p.add_argument("--last", action="store_true",
                   help="export each run's last model, not the one its stopping rule chose (for an ablation)")
    p.add_argument("--suffix", default="", help="append to each exported folder's name (e.g. _laststep)")
    args = p.parse_args(argv)
    runs = sorted(d for d in Path(args.runs).glob(args.glob) if (d / "final_model.zip").is_file() and finished(d))
    if not runs:
        raise SystemExit(f"no finished runs under {args.runs}/{args.glob}")
    written = []
    for run in runs:
        name = re.sub(r"(_s\d+)$", rf"{args.suffix}\1", run.name) if args.suffix else run.name
        written.append(export_run(run, Path(args.out) / name, last=args.last))
    for path in written:
        print(f"{path} ({path.stat().st_size / 1024:.0f} KiB)")
    return written


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))  # evaluate_policy, summarize_runs sit beside this
    main()
