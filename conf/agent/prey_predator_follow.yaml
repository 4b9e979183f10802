# "Always follow the prey" baseline (§4.3.3): Fig. 4.7 with C_H fixed to action 8 (go to the prey).
_target_: hcgl_torchrl.experiments.prey_predator.follow_agent
gamma: 0.99
low:
  sigma: 0.25
  eps: 2.0e-4
  fit_every: 10
  horizon: 10
  max_frequency: 10
  fourier_bounds: thesis
  learn_std: true
