# The HCGL agent of thesis Fig. 4.7 (§4.3.3; settings of REFERENCE §3 "Prey-predator").
_target_: hcgl_torchrl.experiments.prey_predator.hcgl_agent
# C_L's discount (the environment's).
gamma: 0.99
# C_H: the high group (high=dqn|ddqn).
high: ${high}
low:
  # C_L: GPOMDP, diagonal Gaussian linear in a Fourier basis over (heading error, distance),
  # output the predator's [v, omega] in m/s and rad/s (clipped by the environment). The original
  # code's actions are per-step increments [v dt, omega dt]: its initial std 0.1 (the thesis: 0.25)
  # and step 2e-4 are sigma 1.0 and eps 2e-2 here (parameters 1/dt = 10x larger, so eps 100x).
  # Until 2026-12-18: sigma 0.25 and eps 2e-4 read in m/s, a 4x smaller std and a 10x shorter step.
  sigma: 1.0
  # Adaptive (norm-bounded) step of §3.9.1: each update moves the parameters by sqrt(eps).
  eps: 2.0e-2
  # Update after this many induced episodes.
  fit_every: 10
  # Induced episode length (steps).
  horizon: 10
  # Fourier basis: all frequency vectors in {0..max_frequency}^2 (121 features).
  max_frequency: 10
  # Its normalisation: thesis (heading error and distance each to [0, 1]) or orig (the original
  # code's: each input normalised with the other's range; the default since 2026-12-18).
  fourier_bounds: orig
  # Learn the std (the thesis's diagonal Gaussian policy, §3.7) or keep it at sigma.
  learn_std: true
