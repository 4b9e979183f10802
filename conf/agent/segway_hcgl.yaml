# The HCGL agent of thesis Fig. 4.5 (§4.3.2; settings of REFERENCE §3 "Segway").  The learners
# (`learner: rwr|reps` with `beta|eps` under high/low) come from the pair group, pair=rwr_rwr|reps_rwr
# (conf/pair/, default rwr_rwr, set by conf/exp/segway.yaml).
# C_H: alpha_ref = |k_H| * s;  phi = [alpha - alpha_ref, d_alpha, d_beta];
# C_L: u = |k_1| (alpha - alpha_ref) + |k_2| d_alpha + |k_3| d_beta.  No alarms: both decide every step.
_target_: hcgl_torchrl.experiments.segway.hcgl_agent
# Discount of both levels' episodic returns (the environment's).
gamma: 0.99
# Variance of the RWR/REPS weighted fit: true: Z = sum w - sum w^2 / sum w *(orig, MushroomRL), which
# keeps exploring when one episode carries most of the weight; false: maximum likelihood, Z = sum w.
unbiased: true
high:
  learner: rwr
  beta: 1.0e-2
  # k_H ~ N(mu, sigma^2), drawn once per episode; starts at the null gain.
  mu: 0.0
  sigma: 0.02
  # Update after this many of C_H's episodes (= environment episodes) *(orig)*.
  fit_every: 50
low:
  learner: rwr
  beta: 2.0e-3
  # k ~ N(mu, sigma^2 I_3), drawn once per episode.
  mu: 0.0
  sigma: 2.0
  fit_every: 25
# R_L = -e'diag(M)e on phi's output e; fall_reward instead where |alpha| > alpha_max or |s| > s_max
# (the environment's fall/out test on the state reached).
low_reward:
  M: [3.0, 0.1, 0.1]
  fall_reward: -10000.0
  alpha_max: 1.5707963267948966
  s_max: 2.0
