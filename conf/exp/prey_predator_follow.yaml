# @package _global_
# Thesis §4.3.3 baseline: C_H always picks "go to the prey"; C_L learns as in +exp=prey_predator.
defaults:
  - override /env: prey_predator
  - override /agent: prey_predator_follow
name: prey_predator_follow
runs: 1
envs_per_run: 100
trainer:
  epochs: 50
  train_episodes: 1000
  eval_episodes: 500
  steps_per_batch: 22
