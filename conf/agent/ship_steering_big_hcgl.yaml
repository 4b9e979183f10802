# The HCGL agent of thesis Fig. 4.1 on the big field (§4.3.1 "Big environment"): the small
# experiment's graph and learners (ShipHigh / ShipLow defaults), C_H initialised at mu = [500, 500],
# sigma = [255, 255] with adaptive step eps = 50, C_L's induced episode ending within 2 m of the
# set-point *(orig)*.  Fit schedules as the small experiment (the thesis: "the settings for our
# framework are the same of the small environment experiment") in the original code's sense: C_H
# fits 10 times per epoch, every ep_per_epoch // n_iterations_hier = 800 // 10 = 80 of its episodes
# (small: 200 // 10 = 20) *(orig)*; fits every 20 and every 80 compared: docs/ship_steering_big.md,
# "C_H's fit schedule".
defaults:
  - /hcgl_schema/agent/ship_steering_hcgl@_here_
  - _self_
_target_: hcgl_torchrl.experiments.ship_steering.hcgl_agent
high:
  mu: [500.0, 500.0]
  sigma: [255.0, 255.0]
  eps: 50.0
  fit_every: 80
low:
  close: 2.0
