# @package _global_
# Thesis §4.3.2 Segway, HCGL (Fig. 4.5): pair=rwr_rwr (default) | reps_rwr picks the learners of
# C_H / C_L (conf/pair/).  25 epochs x 100 train + 100 eval episodes *(orig)*; C_H frozen (no
# updates, still exploring around its initial gain) for training epochs 1 and 2.
defaults:
  - /pair: rwr_rwr
  - override /env: segway
  - override /agent: segway_hcgl
name: segway_${agent.high.learner}_${agent.low.learner}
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
  # block -> number of first training epochs without learning
  freeze:
    C_H: 2
