# @package _global_
# Thesis §4.3.1 "Big environment": HCGL (Fig. 4.1) on the 1000 m field (uniform start),
# 50 epochs x 800 train + 50 eval episodes.  The original's final J and L beside ours:
# docs/ship_steering_big.md, "Results".
defaults:
  - override /env: ship_steering_big
  - override /agent: ship_steering_big_hcgl
name: ship_steering_big
runs: 5
# 50 environments per run.  With E environments a run's learners fit on episodes drawn with
# parameters several updates old (about E / 20 of C_H's updates on this field), and HCGL's C_H then
# keeps a wide set-point std: fewer environments per run end higher, at the price of more control
# cycles (200 against 50 compared: docs/ship_steering_big.md, "Environments per run").  The original
# ran one environment per run.
envs_per_run: 50
trainer:
  epochs: 50
  train_episodes: 800
  # the thesis's 50 evaluation episodes: with 50 environments, each environment's first evaluation
  # episode (the trainer averages the first eval_episodes in start order); on fresh environments of
  # a saved agent: python -m hcgl_torchrl.runtime.evaluate RUN_DIR --fresh-envs 200
  eval_episodes: 50
