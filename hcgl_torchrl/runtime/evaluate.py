"""The episodes behind a saved epoch's J and L: re-run the evaluation of a checkpoint and describe
the distribution of the episode lengths and returns, per run.

    python -m hcgl_torchrl.runtime.evaluate RUN_DIR --epoch 50 --episodes 500 --out dist.json
    python -m hcgl_torchrl.runtime.evaluate RUN_DIR --fresh-envs 200      # the first-episode protocol

It restores ``RUN_DIR/checkpoints/epoch_NNNN.pt`` (``--epoch``; default ``last.pt``; env and agent
rebuilt from the run's ``config.yaml``, as ``resume=`` does), builds a
:class:`~hcgl_torchrl.runtime.trainer.Trainer` on them and runs
one evaluation phase (learning off, each run's first ``--episodes`` episodes in start order, as the
trainer's evaluation).  It continues the checkpoint's environment and generators, so its J and L
are another draw of that epoch's evaluation, not a copy of ``metrics.csv``.

With ``--fresh-envs N`` it evaluates on a new environment instead (:func:`fresh_env`: the
checkpoint's class and parameters, ``[R, N]`` environments, seeded with ``--seed``), and by default
on ``N`` episodes per run: the first episode of each of the ``N`` environments, every one from the
start distribution and played to its end with the policies fixed, the thesis's evaluation protocol
whatever the episode lengths (the ship-steering big figures of docs/ship_steering_big.md).

Per run it reports J, L, the length quartiles, and how many episodes ran to the horizon
(``--horizon``; default the environment's ``params.horizon``): an episode that is truncated there
never reached its goal (on prey-predator: the prey was not caught).  The JSON also holds the mean
and standard deviation of J and L over the runs.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

__all__ = ["describe_episodes", "evaluate_checkpoint", "evaluate_state", "fresh_env", "over_runs"]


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


def fresh_env(env, envs: int, seed: int):
    """A new environment of ``env``'s class, ``params`` and dtype with ``[R, envs]`` environments (``R``
    as in ``env``), seeded with ``seed``: each environment's first episode starts from the start
    distribution."""
    if isinstance(envs, bool) or not isinstance(envs, int) or envs <= 0:
        raise ValueError(f"fresh_env: envs must be a positive int, got {envs!r}")
    if getattr(env, "params", None) is None or len(env.batch_size) != 2:
        raise ValueError(f"fresh_env: need an [R, E] environment with params to rebuild it from, got "
                         f"{type(env).__name__} with batch {list(env.batch_size)}")
    return type(env)([int(env.batch_size[0]), envs], params=env.params, dtype=env.dtype_, seed=seed)


def evaluate_checkpoint(run_dir, epoch: int | None = None, episodes: int | None = None, horizon: int | None = None,
                        steps_per_batch: int | None = None, fresh_envs: int | None = None,
                        seed: int = 12345) -> list[dict]:
    """:func:`evaluate_state` of ``run_dir``'s checkpoint of ``epoch`` (``None``: the last);
    ``steps_per_batch`` defaults to the run's ``config.yaml``."""
    run_dir = Path(run_dir)
    from hcgl_torchrl.train import restore

    state = restore(run_dir, epoch)   # env and agent rebuilt from the run's config.yaml, then loaded
    if steps_per_batch is None:
        steps_per_batch = int(state["cfg"].trainer.steps_per_batch)
    return evaluate_state(state, episodes, horizon, steps_per_batch, fresh_envs, seed)


def evaluate_state(state: dict, episodes: int | None = None, horizon: int | None = None, steps_per_batch: int = 100,
                   fresh_envs: int | None = None, seed: int = 12345) -> list[dict]:
    """:func:`describe_episodes` of each run's evaluation episodes of a checkpoint's ``state``
    (its ``"agent"``, ``"env"`` and ``"epoch"``): on the checkpoint's environment, or with
    ``fresh_envs`` on :func:`fresh_env` ``(env, fresh_envs, seed)``.  ``episodes`` per run defaults
    to 500, or to ``fresh_envs`` (the first episode of every environment)."""
    from .trainer import Trainer

    env = state["env"] if fresh_envs is None else fresh_env(state["env"], fresh_envs, seed)
    if episodes is None:
        episodes = 500 if fresh_envs is None else fresh_envs
    if horizon is None:
        horizon = getattr(getattr(env, "params", None), "horizon", None)
    trainer = Trainer(env, state["agent"], train_episodes=0, eval_episodes=episodes, steps_per_batch=steps_per_batch)
    rets, lens = trainer.evaluation_episodes()
    return [{"run": r, "epoch": int(state["epoch"]), **describe_episodes(rets[r], lens[r], horizon)}
            for r in range(len(rets))]


def over_runs(results: list[dict]) -> dict:
    """Mean and standard deviation (over runs; 0 for one run) of the runs' J and L."""
    out = {}
    for k in ("J", "L"):
        v = torch.tensor([r[k] for r in results], dtype=torch.float64)
        out[f"{k}_mean"], out[f"{k}_std"] = float(v.mean()), float(v.std()) if len(v) > 1 else 0.0
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--epoch", type=int, default=None, help="checkpoint epoch (default: the last)")
    p.add_argument("--episodes", type=int, default=None,
                   help="evaluation episodes per run (default 500, or --fresh-envs)")
    p.add_argument("--horizon", type=int, default=None, help="default: the environment's params.horizon")
    p.add_argument("--fresh-envs", type=int, default=None,
                   help="evaluate on a new environment of this many environments per run")
    p.add_argument("--seed", type=int, default=12345, help="seed of the --fresh-envs environment")
    p.add_argument("--out", default=None, help="also write the result here as JSON")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    runs = evaluate_checkpoint(a.run_dir, a.epoch, a.episodes, a.horizon, fresh_envs=a.fresh_envs, seed=a.seed)
    text = json.dumps({**over_runs(runs), "runs": runs}, indent=1)
    if a.out:
        Path(a.out).write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
