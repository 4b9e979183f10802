# The HCGL agent of thesis Fig. 4.1 (§4.3.1; settings of REFERENCE §3 "Ship small").
_target_: hcgl_torchrl.experiments.ship_steering.hcgl_agent
# Discount of the environment (R_gamma accumulates with it; C_L's episodic returns too).
gamma: 0.99
high:
  # C_H: GPOMDP on a constant-mean diagonal Gaussian over set-points.
  mu: [75.0, 75.0]
  sigma: [40.0, 40.0]
  # Adaptive (norm-bounded) step of §3.9.1.
  eps: 10.0
  # Update after this many of C_H's induced episodes (= environment episodes).
  fit_every: 20
  # Its reward R_gamma: "discounted" restarts the discount at each decision; "episode_discounted"
  # is the original code's (the discount runs on from the episode start: C_H's return is J).
  reward: discounted
low:
  # C_L: PGPE on u = |k| * heading error, k ~ N(mu, sigma^2) per induced episode.
  mu: 0.0
  sigma: 0.001
  eps: 0.0005
  # Update after this many C_L induced episodes.
  fit_every: 10
  # C_L's induced episode: at most this many steps ...
  horizon: 100
  # ... or until within this distance (m) of the set-point (big field: 2).
  close: 0.2
