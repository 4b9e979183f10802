# @package _global_
# Thesis §4.3.3: HCGL on prey-predator (Fig. 4.7), high=dqn|ddqn; 50 epochs x 1000 train + 500 eval
# episodes (orig). One run by default (the full experiment; its time class: docs/prey_predator.md,
# "Results"); runs=5 or more for figures.
defaults:
  - /high: dqn
  - override /env: prey_predator
  - override /agent: prey_predator_hcgl
name: prey_predator_${high.name}
runs: 1
envs_per_run: 100
# Two intra-op threads: C_H's 500x300x300 gradient products then run on both cores, which shortens
# each DQN update and so the whole run (update rate per thread count: python -m bench.value --threads
# 1|2; wall times of the experiment: docs/prey_predator.md, "Results").
# Use threads=1 when another job shares the cores.
threads: 2
trainer:
  epochs: 50
  train_episodes: 1000
  eval_episodes: 500
  steps_per_batch: 22
