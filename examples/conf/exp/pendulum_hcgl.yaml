# @package _global_
# The two-level Pendulum-v1 agent of examples/pendulum_hcgl.py as an experiment of your own
# (docs/tutorial.md, step 5). From examples/:
#   python -m hcgl_torchrl.train --config-dir conf +exp=pendulum_hcgl
#   python -m hcgl_torchrl.train --config-dir conf -m +exp=pendulum_hcgl seed=0,1   # a sweep
defaults:
  - override /env: null
  - override /agent: null
env:
  _target_: pendulum_hcgl.make_env     # called with batch_size=[runs, envs_per_run] and seed
agent:
  _target_: pendulum_hcgl.make_agent   # called with runs and seed
name: pendulum_hcgl
gamma: 0.99                            # Pendulum-v1 has no gamma of its own
runs: 2
envs_per_run: 4
trainer:
  epochs: 10
  train_episodes: 20
  eval_episodes: 4
