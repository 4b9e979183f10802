# SOME-IRL with an unknown policy model (thesis §5.2.3, Fig. 5.7): irl/experiments/unknown_policy.py.
# Every key can be overridden, e.g. `python train.py +exp=irl_lqr_unknown_policy irl.dims=[2] irl.counts=[10,100]`.
# Which experiment runner reads this group.
experiment: unknown_policy
# State dimensions to run and the true reward weights per dimension (the LQR of §5.6.1).
dims: [2, 3]
omega:
  dim2: [0.3, 0.7]
  dim3: [0.2, 0.7, 0.1]
# Numbers of trajectories N swept; each count gets `repetitions` independent data sets.
counts: [10, 30, 100, 300]
repetitions: 20
# Discount and horizon of the LQR (Appendix A.1); start state fixed (x0 in every coordinate) or uniform
# in [-start_range, start_range] (orig: uniform; here it makes every variant fail, see docs).
gamma: 0.9
horizon: 50
start: fixed
x0: 10.0
start_range: 3.0
# The experts: diagonal gains ~ N(Riccati optimum, expert_var I) (thesis 1e-3), actions
# u = theta * x + expert_std * eps (thesis 0.01; 0: deterministic experts, MLE only).
expert_var: 1.0e-3
expert_std: 0.01
# The learner's policy models: polynomial degrees of the state features (0..5, constant included) and/or
# `diagonal` (the experts' own model, as a reference).
policies: [0, 1, 2, 3]
# Phase 1: some_irl_mle (thesis Fig. 5.7) and/or some_irl_map (Normal-Wishart prior below).
methods: [some_irl_mle]
# MLE on a trajectory whose states do not determine every parameter: pinv (minimum-norm fit) | raise.
singular: pinv
# Projections before phase 2, one variant each: null (none), a component count, or a share of the
# variance to keep in (0, 1); whiten the components (the affine-invariant form of Property 2).
pca: [null, 0.99]
whiten: true
# MAP phase 1 (as conf/irl/lqr.yaml): prior mean of every parameter, kappa_0, dof (null: P + 2), prior mode
# of the experts' covariance.
map_prior:
  mean: 0.0
  kappa: 1.0e-3
  dof: null
  cov: 1.0e-3
# PGPE baseline of SOME-IRL: optimal | component | none.
baseline: optimal
# Pre-processing (orig): drop reward features that are constant or never reached.
drop:
  constant_tol: 1.0e-4
  unseen_tol: 1.0e-6
