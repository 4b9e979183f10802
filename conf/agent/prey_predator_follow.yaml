# "Always follow the prey" baseline (§4.3.3): Fig. 4.7 with C_H fixed to action 8 (go to the prey).
_target_: hcgl_torchrl.experiments.prey_predator.follow_agent
gamma: 0.99
# C_L as in conf/agent/prey_predator_hcgl.yaml (the original code's settings in m/s units).
low:
  sigma: 1.0
  eps: 2.0e-2
  fit_every: 10
  horizon: 10
  max_frequency: 10
  fourier_bounds: orig
  learn_std: true
