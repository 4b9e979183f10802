# Episodic REPS with KL bound eps.
# Fields: hcgl_torchrl.experiments.flat.FlatLearner.
defaults:
  - /hcgl_schema/learner/flat@_here_
  - _self_
name: reps
sigma: 0.4
eps: 1.0
fit_every: 20
