# @package _global_
# A run that finishes in seconds: the fixed-policy Fig. 4.1 agent on ship small.
defaults:
  - override /env: ship_steering_small
  - override /agent: ship_steering_fixed
name: smoke
runs: 2
envs_per_run: 4
trainer:
  epochs: 1
  train_episodes: 4
  eval_episodes: 4
