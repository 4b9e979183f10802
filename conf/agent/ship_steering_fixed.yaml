# Fig. 4.1 graph with fixed (non-learning) policies: a smoke/benchmark agent, not a thesis experiment.
# Its keys (mu, sigma of C_H's set-points; k, C_L's gain) and their defaults are the keyword arguments
# of hcgl_torchrl.experiments.ship_steering.fixed_agent.
defaults:
  - /hcgl_schema/agent/ship_steering_fixed@_here_
  - _self_
_target_: hcgl_torchrl.experiments.ship_steering.fixed_agent
