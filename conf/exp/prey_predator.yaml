# @package _global_
# Thesis §4.3.3: HCGL on prey-predator (Fig. 4.7), high=dqn|ddqn; 50 epochs x 1000 train + 500 eval
# episodes (orig). One run by default (the 60-minute full experiment); runs=5 or more for figures.
defaults:
  - /high: dqn
  - override /env: prey_predator
  - override /agent: prey_predator_hcgl
name: prey_predator_${high.name}
runs: 1
envs_per_run: 100
# Two intra-op threads: C_H's 500x300x300 gradient products then run on both cores (about 13
# instead of 17 ms per update).  The one-run experiment took 41 min with 2 threads on the 2026-12-17
# machine; epochs 1-8 took 607 s against 795 s with 1 thread (with longer episodes), which puts a
# 1-thread run at 54-57 min, close to the 60-minute bar (docs/prey_predator.md, "Results").
# Use threads=1 when another job shares the cores.
threads: 2
trainer:
  epochs: 50
  train_episodes: 1000
  eval_episodes: 500
  steps_per_batch: 22
