# IRL on the non-linear system (thesis §5.6.2, Fig. 5.8-5.10): irl/experiments/nls.py.
# Which experiment runner reads this group.
experiment: nls
# Numbers of trajectories N swept; each count gets `repetitions` independent data sets.
counts: [10, 30, 100, 300, 1000, 3000, 10000]
repetitions: 20
# Discount and horizon of the NLS (Appendix A.2, orig).
gamma: 0.95
horizon: 80
# The experts' distribution N(expert_mean, expert_var I) over the gains of u = theta' x (orig).
expert_mean: [6.5178, -2.5994]
expert_var: 0.1
# Reward features: n[0] x n[1] Gaussian RBFs over [low, high] (GaussianRBF.generate, thesis width rule),
# evaluated on the state before the transition (state) or after it (next).
features:
  n: [5, 5]
  low: [-3.0, -3.0]
  high: [3.0, 3.0]
  evaluated_on: state
# Methods: some_irl (plain), some_irl_hessian, some_irl_curvature, girl.
methods: [some_irl, some_irl_hessian, some_irl_curvature, girl]
# Second-order constraints (orig eps): lambda_max(H) <= -hessian.eps and g'Hg <= -curvature.eps.
# on_infeasible: relax (retry once at relax_fraction of the lowest reachable value) | skip (count as
# failed) | raise (stop with the solver's message).
constraints:
  hessian:
    eps: 0.05
  curvature:
    eps: 0.025
  on_infeasible: relax
  relax_fraction: 0.5
# GIRL: std of its single Gaussian expert (mean gains = expert_mean).
girl_std: 0.1
# PGPE baseline of SOME-IRL: optimal | component | none.
baseline: optimal
# NLS dynamics (envs.nls.NLSParams): thesis coupling 0.2; orig 0.1 with one shared noise draw.
env:
  coupling: 0.2
  shared_noise: false
  noise_std: 0.02
# Imitator for the feature-expectation error: the best gain of this grid under the recovered reward
# (grid points per dimension n, Monte Carlo rollouts per gain).
imitator:
  low: [-2.0, -10.0]
  high: [15.0, 6.0]
  n: [69, 65]
  rollouts: 8
# Pre-processing (orig), as in irl/lqr.yaml.
drop:
  constant_tol: 1.0e-4
  unseen_tol: 1.0e-6
