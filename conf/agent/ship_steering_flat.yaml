# Flat baseline on ship steering: one tiling of 5x5x8 tiles over (x, y, theta), one control block
# (hcgl_torchrl.experiments.flat.flat_agent; the learner's keys: FlatLearner).
defaults:
  - /hcgl_schema/agent/flat@_here_
  - _self_
_target_: hcgl_torchrl.experiments.flat.flat_agent
action_dim: 1
features:
  _target_: hcgl_torchrl.features.Tiles.generate
  n_tilings: 1
  n_tiles: [5, 5, 8]
  low: [0.0, 0.0, -3.141592653589793]
  high: [150.0, 150.0, 3.141592653589793]
  dims: [0, 1, 2]
  in_dim: 4
# The learner group (learner=gpomdp|pgpe|rwr|reps).
learner: ${learner}
