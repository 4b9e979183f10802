"""The top-level keys of a training run (``conf/config.yaml``) as typed dataclasses.

Their values live in ``conf/config.yaml`` (each key has a comment there); these classes say what a
value may be, and :func:`hcgl_torchrl.config.validate` reads them.  Fields without a default must
be present; those with ``None`` may be absent (keys a component's group may leave out).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..experiments.flat import FlatLearner
from ..experiments.prey_predator import PreyHigh
from .fields import setting

__all__ = ["RunConfig", "TrainerConfig", "LoggerConfig", "ShardConfig", "DTYPES", "BACKENDS"]

DTYPES = (None, "float32", "float64")
BACKENDS = ("csv", "wandb")


@dataclass
class TrainerConfig:
    """``trainer.*``: the epoch loop (docs/train.md, "The epoch loop")."""
    epochs: int = setting(ge=0, help="epochs after the initial evaluation (epoch 0)")
    train_episodes: int = setting(ge=0, help="training episodes per run and epoch")
    eval_episodes: int = setting(ge=1, help="evaluation episodes per run and epoch")
    steps_per_batch: int = setting(ge=1, help="control cycles per collector batch")
    max_batches_per_phase: int = setting(ge=1, help="safety bound on collector batches per phase")
    save_transitions: bool = setting(help="save the last evaluation epoch's transitions (read by irl/)")
    synchronous: bool | None = setting(None, help="train in synchronous waves")
    idle_after_quota: bool | None = setting(None, help="a run that has started its train_episodes idles "
                                                       "(no more collecting or learning) until the phase ends")
    freeze: dict[str, int] | None = setting(None, help="block -> number of first training epochs without learning")


@dataclass
class LoggerConfig:
    """``logger.*`` (``logger=csv|wandb``)."""
    backend: str = setting(choices=BACKENDS, help="logger=csv|wandb")
    project: str | None = setting(None, help="W&B project name")
    offline: bool | None = setting(None, help="W&B: write offline (true) or log online")


@dataclass
class ShardConfig:
    """``shard.*``: this job is shard ``index`` of ``count`` jobs of ``runs / count`` runs each, seeded
    ``seed + index * 1_000_000`` (:mod:`hcgl_torchrl.runtime.shards`, docs/cluster.md)."""
    index: int = setting(0, ge=0, help="which shard this job runs (0 .. count - 1)")
    count: int = setting(1, ge=1, help="number of jobs the runs are split over (1: not sharded)")


@dataclass
class RunConfig:
    """Every top-level key of a run.  ``env`` and ``agent`` are checked against their ``_target_``
    factory's signature (:mod:`hcgl_torchrl.config.validation`); ``irl`` by ``irl.experiments``."""
    name: str = setting(nonempty=True, help="the experiment's name (conf/exp/*.yaml set it)")
    seed: int = setting(ge=0, help="seeds of every generator are derived from it")
    runs: int = setting(ge=1, help="the number of runs R")
    envs_per_run: int = setting(ge=1, help="environments per run E")
    gamma: float | None = setting(gt=0, le=1, help="null takes the env's `gamma`")
    observation_key: Any = setting(type=str | list[str], nonempty=True,
                                   help="a key (`observation`, nested as `agent.pos`) or a non-empty list of keys")
    dtype: str | None = setting(choices=DTYPES, help="the simulation's floating dtype; null keeps the env's")
    threads: int = setting(ge=1, help="torch intra-op threads")
    resume: str | None = setting(help="an earlier run directory to continue (null: a fresh run)")
    resume_epoch: int | None = setting(ge=0, help="with resume: the epoch whose checkpoint to continue from "
                                                  "(checkpoints/epoch_NNNN.pt); null: the last")
    progress: bool = setting(help="show a progress bar over epochs")
    trainer: TrainerConfig = setting(help="the epoch loop")
    logger: LoggerConfig = setting(help="the TorchRL logger")
    device: str = setting("cpu", help="cpu, cuda, cuda:N or mps: where the env, the agent and its learners "
                                      "run (docs/device.md)")
    shard: ShardConfig | None = setting(None, help="this job's part of a run sharded over jobs")
    learner: FlatLearner | None = setting(None, help="the flat baselines' learner group")
    high: PreyHigh | None = setting(None, help="prey-predator C_H group (high=dqn|ddqn), read through agent.high")
    env: Any = setting(None, help="the env factory and its keyword arguments")
    agent: Any = setting(None, help="the agent factory and its keyword arguments")
    irl: Any = setting(None, help="the IRL experiments' settings (conf/irl/)")
