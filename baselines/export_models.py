"""Copy finished training runs' final models into ``baselines/models/<ENV>_<MODE>_s<SEED>/`` for committing.

Each folder gets ``final_model.zip`` (the policy's parameters; the Adam optimiser's moment estimates are reset
to a fresh optimiser's, which halves the file and changes no action: ``predict`` never reads them),
``vecnormalize.pkl`` (the observation statistics the policy was trained with), and the run's
``run_config.json``, ``timing.json``, ``run.json`` and ``warm_start.json`` (what it was trained with, how long
it took). ``evaluate_policy.py --model baselines/models/<run>/final_model.zip`` then checks a claim in a
minute without retraining. To continue training, use the run's own checkpoints (they keep the optimiser).

Security: a model ``.zip`` and a ``.pkl`` are Python pickles; loading one runs code chosen by whoever wrote it.
Load only files from a trusted source (these are written by this script from your own runs).

    python baselines/export_models.py --runs baselines/runs --glob '*_s[0-9]' --out baselines/models
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

SIDE_FILES = ("run_config.json", "timing.json", "run.json", "warm_start.json", "vecnormalize.pkl")


def export_run(run: Path, dest: Path) -> Path:
    """Write ``dest/final_model.zip`` (fresh optimiser state) and the side files of ``run``; returns the model."""
    from stable_baselines3 import PPO

    model = PPO.load(run / "final_model.zip", device="cpu")
    policy = model.policy
    policy.optimizer = policy.optimizer_class(policy.parameters(), lr=model.lr_schedule(1.0),
                                              **policy.optimizer_kwargs)  # fmt: skip
    dest.mkdir(parents=True, exist_ok=True)
    model.save(dest / "final_model.zip")
    for name in SIDE_FILES:
        if (run / name).is_file():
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
    args = p.parse_args(argv)
    runs = sorted(d for d in Path(args.runs).glob(args.glob) if (d / "final_model.zip").is_file() and finished(d))
    if not runs:
        raise SystemExit(f"no finished runs under {args.runs}/{args.glob}")
    written = [export_run(run, Path(args.out) / run.name) for run in runs]
    for path in written:
        print(f"{path} ({path.stat().st_size / 1024:.0f} KiB)")
    return written


if __name__ == "__main__":
    main()
