"""Evaluation helpers: roll out scripted policies, summarise episodes, draw thesis-style figures."""

from impedance_gym.evaluation.episodes import (
    EpisodeResult,
    InvalidConfigError,
    evaluate,
    make_env_and_policy,
    run_episode,
    summarize,
)
from impedance_gym.evaluation.plots import thesis_figure

__all__ = [
    "EpisodeResult",
    "InvalidConfigError",
    "evaluate",
    "make_env_and_policy",
    "run_episode",
    "summarize",
    "thesis_figure",
]
