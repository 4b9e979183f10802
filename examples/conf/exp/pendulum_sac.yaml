# @package _global_
# The Pendulum-v1 agent with a SAC low level (examples/pendulum_sac.py) as an experiment of your own.
# From examples/:  python -m hcgl_torchrl.train --config-dir conf +exp=pendulum_sac
defaults:
  - pendulum_hcgl          # everything of conf/exp/pendulum_hcgl.yaml ...
agent:
  _target_: pendulum_sac.make_agent   # ... but this agent factory
  initial_size: 500                   # C_L's warm-up: transitions per run before SAC's first update
name: pendulum_sac
