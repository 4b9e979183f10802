# Reward features of the NLS experiment for `python -m irl.cli --features ...`: 5x5 Gaussian RBFs over
# [-3, 3]^2 of the state before the transition (thesis §5.6.2; for the next state add "on": next,
# quoted: YAML reads a bare on as a boolean).
_target_: irl.StateFeatures
features:
  _target_: hcgl_torchrl.features.GaussianRBF.generate
  n_centers_per_dim: [5, 5]
  low: [-3.0, -3.0]
  high: [3.0, 3.0]
