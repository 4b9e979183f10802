# @package _global_
# Thesis §4.3.1 "Big environment": HCGL (Fig. 4.1) on the 1000 m field (uniform start),
# 50 epochs x 800 train + 50 eval episodes.  Original final J -87.3 +- 2.1, L 244.
defaults:
  - override /env: ship_steering_big
  - override /agent: ship_steering_big_hcgl
exp: ship_steering_big
runs: 5
envs_per_run: 200
trainer:
  epochs: 50
  train_episodes: 800
  eval_episodes: 50
