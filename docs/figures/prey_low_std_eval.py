"""A saved prey-predator agent evaluated with C_L's standard deviation replaced (learning off).

    python docs/figures/prey_low_std_eval.py RUN_DIR --epoch 50 --std 0.25 [--episodes 500]

Loads the checkpoint, sets every entry of C_L's learned ``sigma`` to ``--std`` (``keep``: leave it),
and runs the evaluation of :func:`hcgl_torchrl.runtime.evaluate.evaluate_checkpoint` on the
checkpoint's environment (the same draws as ``python -m hcgl_torchrl.runtime.evaluate RUN_DIR
--epoch K``, up to the changed std).  Prints per run J, L and the share of episodes at the horizon.
Used by docs/prey_predator.md, "Why the predator does not finish".
"""
from __future__ import annotations

import argparse
import json

import torch

from hcgl_torchrl.runtime.evaluate import describe_episodes
from hcgl_torchrl.runtime.outputs import RunDir
from hcgl_torchrl.runtime.trainer import Trainer


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--epoch", type=int, default=None)
    ap.add_argument("--std", default="keep")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--steps-per-batch", type=int, default=22)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    state = RunDir.load_checkpoint(a.run_dir, a.epoch)
    policy = state["agent"].blocks["C_L"].policy
    if a.std != "keep":
        with torch.no_grad():
            policy.sigma.fill_(float(a.std))
    trainer = Trainer(state["env"], state["agent"], train_episodes=0, eval_episodes=a.episodes,
                      steps_per_batch=a.steps_per_batch)
    rets, lens = trainer.evaluation_episodes()
    horizon = state["env"].params.horizon
    print(json.dumps({"std": a.std, "sigma_used": policy.sigma.tolist(),
                      "runs": [describe_episodes(rets[r], lens[r], horizon) for r in range(len(rets))]}))


if __name__ == "__main__":
    main()
