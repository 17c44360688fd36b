"""Learning curve of a train_ppo.py run: training episodes (Monitor) and EvalCallback evaluations.

    python baselines/plot_learning_curve.py baselines/runs/button_goal_delta_s0 --out baselines/results/curve.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def load_monitor(run: Path):
    """Training episodes of all workers, ordered by wall time: (cumulative env steps, return, success)."""
    import pandas as pd

    frames = [pd.read_csv(f, skiprows=1) for f in sorted((run / "monitor").glob("*.monitor.csv"))]
    frames = [f for f in frames if len(f)]
    if not frames:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    df = pd.concat(frames).sort_values("t")
    return df["l"].cumsum().to_numpy(), df["r"].to_numpy(), df["is_success"].astype(float).to_numpy()


def smooth(x: np.ndarray, n: int) -> np.ndarray:
    if len(x) < n:
        return x
    return np.convolve(x, np.ones(n) / n, mode="valid")


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", help="the --out directory of train_ppo.py")
    p.add_argument("--out", default=None, help="PNG (default: <run>/learning_curve.png)")
    p.add_argument("--window", type=int, default=100, help="training episodes in the moving average")
    args = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(args.run)
    steps, returns, success = load_monitor(run)
    evals = np.load(run / "eval" / "evaluations.npz")
    fig, (ax_r, ax_s) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    n = args.window
    if len(steps):
        ax_r.plot(steps, returns, ".", ms=1, alpha=0.2, color="C0")
        ax_r.plot(steps[len(steps) - len(smooth(returns, n)):], smooth(returns, n), color="C0",
                  label=f"training episodes ({n}-episode mean)")
        ax_s.plot(steps[len(steps) - len(smooth(success, n)):], smooth(success, n), color="C0",
                  label="training episodes (stochastic policy)")
    t = evals["timesteps"]
    ax_r.errorbar(t, evals["results"].mean(1), yerr=evals["results"].std(1), fmt="o-", ms=3, color="C1",
                  label=f"evaluation ({evals['results'].shape[1]} episodes, deterministic)")
    if "successes" in evals.files:
        ax_s.plot(t, evals["successes"].mean(1), "o-", ms=3, color="C1", label="evaluation (deterministic)")
    ax_r.set_yscale("symlog", linthresh=10)  # a few early episodes reach large negative returns (ctrl term)
    ax_r.set_ylabel("episode return (symlog)")
    ax_s.set_ylabel("success rate")
    ax_s.set_ylim(-0.05, 1.05)
    ax_s.set_xlabel("environment steps")
    ax_r.legend(fontsize=8)
    ax_s.legend(fontsize=8)
    title = run.name
    cfg = run / "run_config.json"
    if cfg.is_file():
        import json

        c = json.loads(cfg.read_text())
        title = f"PPO {c['env']} {c['action_mode']}, stiffness {c['env_kwargs'].get('stiffness')}, seed {c['seed']}"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(args.out) if args.out else run / "learning_curve.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(out)
    return out


if __name__ == "__main__":
    main()
