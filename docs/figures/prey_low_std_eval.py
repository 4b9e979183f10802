"""A saved prey-predator agent evaluated with C_L's standard deviation replaced (learning off).

    python docs/figures/prey_low_std_eval.py RUN_DIR --epoch 50 --std 0.25 [--episodes 500]

Loads the checkpoint, sets every entry of C_L's learned ``sigma`` to ``--std`` (``keep``: leave it),
and runs the evaluation of :func:`hcgl_torchrl.runtime.evaluate.evaluate_state` on the
checkpoint's environment (the same draws as ``python -m hcgl_torchrl.runtime.evaluate RUN_DIR
--epoch K``, up to the changed std).  Prints per run J, L and the share of episodes at the horizon.
Used by docs/prey_predator.md, "Why the predator does not finish".
"""
from __future__ import annotations

import argparse
import json

import torch

from hcgl_torchrl.runtime.evaluate import evaluate_state
from hcgl_torchrl.train import restore


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--epoch", type=int, default=None)
    ap.add_argument("--std", default="keep")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--steps-per-batch", type=int, default=22)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    state = restore(a.run_dir, a.epoch)   # env and agent rebuilt from the run's config.yaml
    policy = state["agent"].blocks["C_L"].policy
    if a.std != "keep":
        with torch.no_grad():
            policy.sigma.fill_(float(a.std))
    runs = evaluate_state(state, a.episodes, steps_per_batch=a.steps_per_batch)
    print(json.dumps({"std": a.std, "sigma_used": policy.sigma.tolist(), "runs": runs}))


if __name__ == "__main__":
    main()
