# @package _global_
# Thesis §4.3.1 flat baselines on the small field: learner=gpomdp|pgpe|rwr|reps.
defaults:
  - override /env: ship_steering_small
  - override /agent: ship_steering_flat
name: ship_steering_small_flat_${learner.name}
runs: 20
envs_per_run: 20
trainer:
  epochs: 25
  train_episodes: 200
  eval_episodes: 50
