# @package _global_
# Thesis §4.3.1 "Small environment": HCGL (Fig. 4.1), 25 epochs x 200 train + 50 eval episodes.
defaults:
  - override /env: ship_steering_small
  - override /agent: ship_steering_hcgl
name: ship_steering_small
runs: 20
envs_per_run: 20
trainer:
  epochs: 25
  train_episodes: 200
  eval_episodes: 50
