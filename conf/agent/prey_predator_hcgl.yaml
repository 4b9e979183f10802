# The HCGL agent of thesis Fig. 4.7 (§4.3.3, the original code's settings).  C_H's settings are the
# high group's (high=dqn|ddqn, conf/high/; hcgl_torchrl.experiments.prey_predator.PreyHigh), C_L's
# the fields of PreyLow (agent.low.*, `--cfg job` shows them all).
defaults:
  - /hcgl_schema/agent/prey_predator_hcgl@_here_
  - _self_
_target_: hcgl_torchrl.experiments.prey_predator.hcgl_agent
high: ${high}
