# @package _global_
# Thesis §4.3.1 "Big environment": the Ghavamzadeh two-level agent (Fig. 4.3) on the 1000 m field,
# 50 epochs x 800 train + 50 eval episodes.  Original final J -92.7 +- 2.4, L 163.
defaults:
  - override /env: ship_steering_big
  - override /agent: ship_steering_big_ghavamzadeh
exp: ship_steering_big_ghavamzadeh
runs: 5
# 200 environments per run: a control cycle costs about the same for 250 or 1000 environments, and a
# 50-epoch run at 50 per run did not fit this machine (an epoch took ~8 min; docs/ship_steering_big.md).
envs_per_run: 200
trainer:
  epochs: 50
  train_episodes: 800
  # the thesis evaluates 50 episodes; here every environment's first evaluation episode (the trainer
  # averages the first eval_episodes in start order); on fresh environments of a saved agent:
  # python -m hcgl_torchrl.runtime.evaluate RUN_DIR --fresh-envs 200
  eval_episodes: 200
