"""The episodes behind a saved epoch's J and L: re-run the evaluation of a checkpoint and describe
the distribution of the episode lengths and returns, per run.

    python -m hcgl_torchrl.runtime.evaluate RUN_DIR --epoch 50 --episodes 500 --out dist.json

It loads ``RUN_DIR/checkpoints/epoch_NNNN.pt`` (``--epoch``; default ``last.pt``), builds a
:class:`~hcgl_torchrl.runtime.trainer.Trainer` on the checkpoint's agent and environment and runs
one evaluation phase (learning off, each run's first ``--episodes`` episodes in start order, as the
trainer's evaluation).  It continues the checkpoint's environment and generators, so its J and L
are another draw of that epoch's evaluation, not a copy of ``metrics.csv``.  Per run it reports J,
L, the length quartiles, and how many episodes ran to the horizon (``--horizon``; default the
environment's ``params.horizon``): an episode that is truncated there never reached its goal
(on prey-predator: the prey was not caught).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

__all__ = ["describe_episodes", "evaluate_checkpoint"]


def describe_episodes(returns: list[float], lengths: list[int], horizon: int | None) -> dict:
    """J (mean return), L (mean length), the length quartiles (``sorted[n // 4]``, ``[n // 2]``,
    ``[3n // 4]``) and, with a ``horizon``, the count and share of episodes of that length and the
    mean length of the others."""
    n = len(lengths)
    if n == 0 or len(returns) != n:
        raise ValueError(f"describe_episodes: need as many returns as lengths, at least one; got "
                         f"{len(returns)} and {n}")
    s = sorted(lengths)
    out = {"episodes": n, "J": sum(returns) / n, "L": sum(lengths) / n,
           "L_quartiles": [s[n // 4], s[n // 2], s[(3 * n) // 4]]}
    if horizon is not None:
        short = [x for x in lengths if x < horizon]
        out.update(at_horizon=n - len(short), share_at_horizon=(n - len(short)) / n,
                   L_of_the_others=sum(short) / len(short) if short else None)
    return out


def evaluate_checkpoint(run_dir, epoch: int | None = None, episodes: int = 500, horizon: int | None = None,
                        steps_per_batch: int | None = None) -> list[dict]:
    """:func:`describe_episodes` of each run's evaluation episodes from ``run_dir``'s checkpoint of
    ``epoch`` (``None``: the last).  ``steps_per_batch`` defaults to the run's ``config.yaml``."""
    from omegaconf import OmegaConf

    from .outputs import RunDir
    from .trainer import Trainer

    run_dir = Path(run_dir)
    state = RunDir.load_checkpoint(run_dir, epoch)
    if steps_per_batch is None:
        cfg = run_dir / "config.yaml"
        steps_per_batch = int(OmegaConf.load(cfg).trainer.steps_per_batch) if cfg.is_file() else 100
    env = state["env"]
    if horizon is None:
        horizon = getattr(getattr(env, "params", None), "horizon", None)
    trainer = Trainer(env, state["agent"], train_episodes=0, eval_episodes=episodes, steps_per_batch=steps_per_batch)
    rets, lens = trainer.evaluation_episodes()
    return [{"run": r, "epoch": int(state["epoch"]), **describe_episodes(rets[r], lens[r], horizon)}
            for r in range(len(rets))]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--epoch", type=int, default=None, help="checkpoint epoch (default: the last)")
    p.add_argument("--episodes", type=int, default=500, help="evaluation episodes per run")
    p.add_argument("--horizon", type=int, default=None, help="default: the environment's params.horizon")
    p.add_argument("--out", default=None, help="also write the result here as JSON")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    res = evaluate_checkpoint(a.run_dir, a.epoch, a.episodes, a.horizon)
    text = json.dumps(res, indent=1)
    if a.out:
        Path(a.out).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
