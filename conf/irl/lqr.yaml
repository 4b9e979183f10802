# IRL on the LQR (thesis §5.6.1, Fig. 5.3-5.6): irl/experiments/lqr.py.  Every key can be overridden,
# e.g. `python train.py +exp=irl_lqr irl.repetitions=5 irl.counts=[10,100]`.
# Which experiment runner reads this group.
experiment: lqr
# State dimensions to run (A = B = I, the reward family of lqr_irl_matrices).
dims: [2, 3]
# True reward weights omega* (a point of the simplex per dimension). null: the thesis's (orig), [0.3, 0.7]
# in 2-D and [0.2, 0.7, 0.1] in 3-D (irl.experiments.lqr.DEFAULT_OMEGA). A list sets omega* of the one
# dimension run (irl.dims=[2] irl.omega=[0.4,0.6]); per dimension, the others keeping the thesis's:
# +irl.omega.dim2=[0.4,0.6] or irl.omega={dim2:[0.4,0.6],dim3:[0.5,0.3,0.2]}.
omega: null
# Numbers of trajectories N swept; each count gets `repetitions` independent data sets.
counts: [10, 20, 50, 100, 200, 500, 1000]
repetitions: 20
# Discount and horizon of the LQR (Appendix A.1).
gamma: 0.9
horizon: 50
# Start state: fixed (x0 in every coordinate, the IRL protocol) or uniform in [-start_range, start_range]
# (orig variant; a random start makes every constant-baseline estimator much worse).
start: fixed
x0: 10.0
start_range: 3.0
# Variance of the experts' diagonal gains around the Riccati optimum (thesis 1e-3; orig 1e-2).
expert_var: 1.0e-3
# Action std of the stochastic experts of the MLE / MAP variants (thesis 0.01).
stochastic_std: 0.01
# GIRL: std of its single Gaussian expert, and its gradient estimator (gpomdp | reinforce).
girl_std: 0.05
girl_estimator: gpomdp
# PGPE baseline of SOME-IRL: optimal (per feature, Zhao et al.) | component | none.
baseline: optimal
# Methods: some_irl (known distribution), em_irl, girl, some_irl_mle, some_irl_map.
methods: [some_irl, em_irl, girl, some_irl_mle, some_irl_map]
# MAP phase 1: Normal-Wishart prior (mean mu_0, kappa_0, dof nu_0 (null: P + 2, orig), cov = prior mode of
# the experts' covariance).
map_prior:
  mean: 0.0
  kappa: 1.0e-3
  dof: null
  cov: 1.0e-3
# EM-IRL temperature beta of the exponential weights (thesis: 1).
emirl_beta: 1.0
# Pre-processing (orig): drop features whose return varies by <= constant_tol across trajectories, or
# whose normalised mean return is <= unseen_tol.
drop:
  constant_tol: 1.0e-4
  unseen_tol: 1.0e-6
