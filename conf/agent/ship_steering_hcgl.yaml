# The HCGL agent of thesis Fig. 4.1 (§4.3.1, small field).  Every setting and its default is a field of
# hcgl_torchrl.experiments.ship_steering.ShipHigh (agent.high.*) / ShipLow (agent.low.*); the
# schema entry below puts them all here (`--cfg job` shows them), this file only names the factory.
defaults:
  - /hcgl_schema/agent/ship_steering_hcgl@_here_
  - _self_
_target_: hcgl_torchrl.experiments.ship_steering.hcgl_agent
