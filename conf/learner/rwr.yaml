# Reward-weighted regression, exponential transform with temperature beta.
# Fields: hcgl_torchrl.experiments.flat.FlatLearner.
defaults:
  - /hcgl_schema/learner/flat@_here_
  - _self_
name: rwr
sigma: 0.4
beta: 0.7
fit_every: 20
# Weighted fit with the unbiased variance estimate (as the original code); false: plain weighted ML,
# whose variance collapses within a few epochs here and stalls the search (docs/ship_steering.md,
# "Where we depart and what we found").
unbiased: true
