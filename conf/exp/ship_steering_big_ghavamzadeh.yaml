# @package _global_
# Thesis §4.3.1 "Big environment": the Ghavamzadeh two-level agent (Fig. 4.3) on the 1000 m field,
# 50 epochs x 800 train + 50 eval episodes.  Original final J -92.7 +- 2.4, L 163.
defaults:
  - override /env: ship_steering_big
  - override /agent: ship_steering_big_ghavamzadeh
exp: ship_steering_big_ghavamzadeh
runs: 5
envs_per_run: 50
trainer:
  epochs: 50
  train_episodes: 800
  eval_episodes: 50
