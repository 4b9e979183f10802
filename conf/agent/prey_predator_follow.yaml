# "Always follow the prey" baseline (§4.3.3): Fig. 4.7 with C_H fixed to action 8 (go to the prey);
# C_L as in conf/agent/prey_predator_hcgl.yaml (hcgl_torchrl.experiments.prey_predator.PreyLow).
defaults:
  - /hcgl_schema/agent/prey_predator_follow@_here_
  - _self_
_target_: hcgl_torchrl.experiments.prey_predator.follow_agent
