"""Experiment runtime: epoch loop, episode statistics, outputs and checkpoints (docs/train.md)."""
from .episodes import EpisodeTracker
from .trainer import EpochResult, Trainer

__all__ = ["EpisodeTracker", "Trainer", "EpochResult"]
