# The Ghavamzadeh baseline of thesis Fig. 4.3 (§4.3.1 "Big environment"; REFERENCE §3 "Ship big"):
# Q(lambda) on a 20x20 tiling of (x, y) over 8 directions, a selector over the straight / diagonal
# subtask controllers (GPOMDP), a hold of the subtask start and the roto-translation into the
# subtask frame.  See hcgl_torchrl/experiments/ghavamzadeh.py for every interpretation.
_target_: hcgl_torchrl.experiments.ghavamzadeh.ghavamzadeh_agent
# Q(lambda) keeps one eligibility trace per environment.
n_envs: ${envs_per_run}
high:
  # phi: n_tiles x n_tiles grid over the 1000 m field.
  n_tiles: 20
  gamma: 0.99
  lam: 0.9
  lr: 0.08
  traces: accumulating
  # mdp: fixed per-decision discount gamma (the original's view of each level); smdp: gamma^N.
  target: mdp
  # epsilon-greedy: epsilon for the first epsilon_delay training episodes (4 epochs x 800), then
  # divided by epsilon_factor every epsilon_every episodes.
  epsilon: 0.1
  epsilon_delay: 3200
  epsilon_factor: 1.01
  epsilon_every: 50
  # R_H: reward for crossing the gate.
  gate_reward: 100.0
low:
  # Both subtask controllers: diagonal Gaussian, mean linear in Tiles.generate(n_tilings, n_tiles)
  # over (x', y', theta') in [0,150]^2 x [-pi, pi]; learned std starting at sigma.
  sigma: 0.03
  n_tilings: 3
  n_tiles: [5, 5, 10]
  # GPOMDP: norm-bounded step eps = lr (step: adaptive, our default) or the thesis's fixed
  # learning rate (step: fixed), with which the std blows up from 0.03 to ~4000 in three updates
  # (see hcgl_torchrl/experiments/ghavamzadeh.py).
  lr: 0.08
  step: adaptive
  # update after this many induced episodes *(orig)*
  fit_every: 50
  gamma: 0.99
  # safety bound on a subtask episode (steps; null: none, as the thesis).
  horizon: 300
