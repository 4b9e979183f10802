# C_H of the prey-predator HCGL agent (thesis §4.3.3): DQN over 9 actions (8 set-points 1 m around the
# held position, 8 = go to the prey), Boltzmann exploration.  Every setting and its default is a field
# of hcgl_torchrl.experiments.prey_predator.PreyHigh (`--cfg job` shows them), e.g.
# decisions_per_update 10 (1 is the faithful schedule, docs/prey_predator.md "Cost").
defaults:
  - /hcgl_schema/high/prey_predator@_here_
  - _self_
name: dqn
