# @package _global_
# Thesis §4.3.1 "Big environment": the Ghavamzadeh two-level agent (Fig. 4.3) on the 1000 m field,
# 50 epochs x 800 train + 50 eval episodes.  The original's final J and L beside ours:
# docs/ship_steering_big.md, "Results".
defaults:
  - override /env: ship_steering_big
  - override /agent: ship_steering_big_ghavamzadeh
name: ship_steering_big_ghavamzadeh
runs: 5
# 50 environments per run, as the HCGL experiment: with E environments a run's learners fit on
# episodes drawn with parameters several updates old.  This agent learns faster early with 50 than
# with 200 and ends level with it (docs/ship_steering_big.md, "Environments per run").  The original
# ran one environment per run.
envs_per_run: 50
trainer:
  epochs: 50
  train_episodes: 800
  # the thesis's 50 evaluation episodes: with 50 environments, each environment's first evaluation
  # episode (the trainer averages the first eval_episodes in start order); on fresh environments of
  # a saved agent: python -m hcgl_torchrl.runtime.evaluate RUN_DIR --fresh-envs 200
  eval_episodes: 50
