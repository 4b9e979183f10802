# Reward features of the difficult ship IRL experiment for `python -m irl.cli --features ...`: one
# 20x20 tiling of the field [0, 150]^2 over (x, y) of the state before the transition (thesis §5.6.3;
# the features of `+exp=irl_ship`, irl/experiments/ship_rl.py reward_features), data from
# `python -m irl.experiments.generate ship`.
_target_: irl.StateFeatures
features:
  _target_: hcgl_torchrl.features.Tiles.generate
  n_tilings: 1
  n_tiles: [20, 20]
  low: [0.0, 0.0]
  high: [150.0, 150.0]
  dims: [0, 1]
  in_dim: 4
