# @package hydra.sweeper
# The adaptive steps eps (thesis §3.9.1) of ship small's two levels, C_H (GPOMDP) and C_L (PGPE),
# searched on a log scale around their defaults (10 and 5e-4) to maximise the final J:
#   python train.py -m +exp=ship_steering_small hydra/sweeper=ship_small_eps  (docs/cluster.md)
defaults:
  - optuna_max_j
  - _self_
n_trials: 8
params:
  agent.high.eps: tag(log, interval(1.0, 100.0))
  agent.low.eps: tag(log, interval(5.0e-5, 5.0e-3))
sampler:
  # TPE after 4 random trials (Optuna's default waits for 10).
  n_startup_trials: 4
