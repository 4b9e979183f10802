# @package _global_
# IRL -> HRL (docs/irl_to_hcgl.md): SOME-IRL recovers C_L's reward from expert demonstrations, then the
# HCGL agent of +exp=ship_steering_small (same env, learners and settings) trains on it; both agents
# (true R_L, recovered) are evaluated under the env's true reward.  10 runs x 10 epochs (the thesis's 25:
# trainer.epochs=25).  Tiny run: runs=2 trainer.epochs=1 trainer.train_episodes=20 trainer.eval_episodes=5
# irl.demo_steps=200.
defaults:
  - /irl: to_hcgl
  - override /env: ship_steering_small
  - override /agent: ship_steering_hcgl
name: irl_to_hcgl
runs: 10
envs_per_run: 20
trainer:
  epochs: 10
  train_episodes: 200
  eval_episodes: 50
