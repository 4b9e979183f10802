# GPOMDP, Gaussian policy linear in the features (thesis §4.3.1 flat baseline).
# Fields: hcgl_torchrl.experiments.flat.FlatLearner.
defaults:
  - /hcgl_schema/learner/flat@_here_
  - _self_
name: gpomdp
# Initial standard deviation of the Gaussian policy.
sigma: 0.1
# Adaptive step bound (§3.9.1).
eps: 1.0e-5
# Update every this many episodes.
fit_every: 40
