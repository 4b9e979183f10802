# @package _global_
# Thesis §4.3.2 flat baselines on the Segway: learner=rwr (default) | reps, the composed Fig. 4.5
# policy with sigma 2 (conf/agent/segway_flat.yaml).  25 epochs x 100 train + 100 eval *(orig)*.
defaults:
  - override /env: segway
  - override /agent: segway_flat
  - override /learner: rwr
name: segway_flat_${learner.name}
runs: 10
# 25 envs per run in synchronous waves (trainer.synchronous): an env whose episode ended waits
# for the other envs of its run, so each learner call sees one wave of 25 complete episodes of
# one distribution, the next wave the updated one -- the original's one sequential env
# (docs/segway.md, "Synchronous waves").
envs_per_run: 25
trainer:
  epochs: 25
  train_episodes: 100
  eval_episodes: 100
  synchronous: true
  # waves start at batch ends; 100 divides the 1500-step horizon, so a balanced wave ends at one
  steps_per_batch: 100
