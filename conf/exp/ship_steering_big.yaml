# @package _global_
# Thesis §4.3.1 "Big environment": HCGL (Fig. 4.1) on the 1000 m field (uniform start),
# 50 epochs x 800 train + 50 eval episodes.  Original final J -87.3 +- 2.1, L 244.
defaults:
  - override /env: ship_steering_big
  - override /agent: ship_steering_big_hcgl
name: ship_steering_big
runs: 5
# 50 environments per run (until 2026-12-17: 200).  With E environments a run's learners fit on
# episodes drawn with parameters several updates old (about E / 20 of C_H's updates on this field),
# and HCGL's C_H then keeps a wide set-point std: 20 runs ended at J -89.2 with 200 per run, -88.0
# (mean of epochs 41-50) with 50, in 1.4x the wall time (docs/ship_steering_big.md, "Environments
# per run").  The original ran one environment per run.
envs_per_run: 50
trainer:
  epochs: 50
  train_episodes: 800
  # the thesis's 50 evaluation episodes: with 50 environments, each environment's first evaluation
  # episode (the trainer averages the first eval_episodes in start order); on fresh environments of
  # a saved agent: python -m hcgl_torchrl.runtime.evaluate RUN_DIR --fresh-envs 200
  eval_episodes: 50
