# PGPE, deterministic linear policy, diagonal Gaussian over its parameters.
# Fields: hcgl_torchrl.experiments.flat.FlatLearner.
defaults:
  - /hcgl_schema/learner/flat@_here_
  - _self_
name: pgpe
sigma: 0.4
eps: 1.5
fit_every: 20
