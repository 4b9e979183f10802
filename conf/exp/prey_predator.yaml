# @package _global_
# Thesis §4.3.3: HCGL on prey-predator (Fig. 4.7), high=dqn|ddqn; 50 epochs x 1000 train + 500 eval
# episodes (orig). One run by default (the 60-minute full experiment); runs=5 or more for figures.
defaults:
  - /high: dqn
  - override /env: prey_predator
  - override /agent: prey_predator_hcgl
exp: prey_predator_${high.name}
runs: 1
envs_per_run: 100
trainer:
  epochs: 50
  train_episodes: 1000
  eval_episodes: 500
  steps_per_batch: 22
