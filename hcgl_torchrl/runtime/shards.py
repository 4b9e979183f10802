"""Runs sharded over jobs (docs/cluster.md, "Sharding"): ``shard.index`` of ``shard.count`` jobs.

An R-run experiment (``runs=R``) split as ``shard.count=K`` jobs runs ``R / K`` runs in each job; job
``k`` (``shard.index=k``) holds the experiment's runs ``k R/K .. (k+1) R/K - 1`` and seeds every
generator from ``seed + k * SEED_STRIDE`` instead of ``seed``, so that no two shards share a
generator seed (an experiment derives its generators' seeds from ``seed`` with offsets below
:data:`SEED_STRIDE`: ``seed + 1`` for the agent, ``+ 7919``, ``+ 104729``, ...).  Shard 0 and an
unsharded run (``count = 1``) use ``seed`` itself: ``shard.count=1`` is the plain experiment.

Why a shard is a run of its own seed and not a slice of the one-job experiment: every env, policy
and learner draws its random numbers for the whole ``[R, E]`` batch from one ``torch.Generator``
(one draw per call, no loop over runs), so run ``r``'s numbers depend on ``R``; and a phase of the
trainer lasts until the slowest run of the job has its episodes (:mod:`~.trainer`), so what a run
learns from depends on which runs share its job.  ``python -m hcgl_torchrl.runtime.merge`` joins the
shards' run directories into one (:mod:`~.merge`).
"""
from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from ..config.fields import ConfigError

__all__ = ["SEED_STRIDE", "shard_of", "job_seed", "job_config", "check_shard"]

#: Seed distance between two shards of one experiment: shard ``k`` seeds its generators from
#: ``seed + k * SEED_STRIDE``.  Above every offset an experiment adds to ``seed`` (the largest is
#: ``+ 104729 + 1``, prey-predator's and the Ghavamzadeh agent's high-level learner).
SEED_STRIDE = 1_000_000


def shard_of(cfg) -> tuple[int, int]:
    """``(index, count)`` of ``cfg.shard``; ``(0, 1)`` when the key is absent or null."""
    node = cfg.get("shard") if hasattr(cfg, "get") else None
    if node is None:
        return 0, 1
    return int(node.get("index", 0)), int(node.get("count", 1))


def job_seed(seed: int, index: int) -> int:
    """The seed of shard ``index``'s generators: ``seed + index * SEED_STRIDE``."""
    return int(seed) + int(index) * SEED_STRIDE


def check_shard(c) -> None:
    """One-line :class:`ConfigError` when ``shard`` does not split ``runs``: ``index`` must be below
    ``count`` and ``runs`` a multiple of ``count``; IRL experiments (``irl``) are not sharded."""
    index, count = shard_of(c)
    if count == 1 and index == 0:
        return
    if index >= count:
        raise ConfigError("shard.index", f"config key `shard.index` = {index} must be below shard.count = {count}: "
                                         f"sweep it as -m shard.index=0,...,{count - 1}")
    if c.get("irl") is not None:
        raise ConfigError("shard.count", f"config key `shard.count` = {count}: IRL experiments are not sharded; "
                                         f"leave shard at its default {{index: 0, count: 1}}")
    runs = int(c.get("runs"))
    if runs % count:
        raise ConfigError("shard.count", f"config key `shard.count` = {count} does not divide runs = {runs}: each of "
                                         f"the {count} jobs runs runs / shard.count runs; pick a count that divides "
                                         f"{runs}, or change runs=")


def job_config(cfg: DictConfig) -> DictConfig:
    """The config one job runs: ``cfg`` itself when it is not sharded, else a copy with
    ``runs = runs / count``, ``seed = job_seed(seed, index)`` and ``shard`` null (so applying it
    twice changes nothing)."""
    index, count = shard_of(cfg)
    if count == 1 and index == 0:
        return cfg
    check_shard(cfg)
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    out.runs = int(cfg.runs) // count
    out.seed = job_seed(cfg.seed, index)
    out.shard = None
    return out
