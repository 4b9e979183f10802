# IRL on the difficult ship steering (thesis §5.6.3, Fig. 5.12-5.13): irl/experiments/ship.py, docs/irl_ship.md.
# Which experiment runner reads this group.
experiment: ship
# Numbers of expert trajectories N swept; each count gets `repetitions` independent data sets.
counts: [10, 30, 100, 300]
repetitions: 2
# Discount of the ship (Appendix A.3) and the episode cut (the environment's horizon is 5000; with
# gamma 0.99 the steps after 400 weigh 0.99^400 < 2% of a return, and the trained expert reaches the
# gate well within 400 steps, docs/irl_ship.md).
gamma: 0.99
horizon: 400
# Methods: some_irl (plain), some_irl_hessian, some_irl_curvature, csi, scirl.
methods: [some_irl, some_irl_hessian, some_irl_curvature, csi, scirl]
# PGPE baseline of SOME-IRL: optimal | component | none.
baseline: optimal
# The experts: theta_i ~ N(theta_R, var I) with theta_R trained by REINFORCE on the true reward from 0,
# linear in policy_rbf Gaussian RBFs over (x, y, theta, omega) (thesis: 3x3x6x2, 25% overlap, var 0.1).
# REINFORCE (hcgl_torchrl.learners.REINFORCE; one EpisodeRunner wave of n_episodes episodes per run and
# iteration): iterations, n_episodes, exploration std, adaptive step bound eps.
expert:
  var: 0.1
  policy_rbf: [3, 3, 6, 2]
  reinforce:
    iterations: 80
    n_episodes: 20
    std: 0.05
    eps: 0.01
# Reward features over (x, y): tiles (thesis) or rbf, n[0] x n[1] over the field.
reward_features:
  kind: tiles
  n: [20, 20]
# REINFORCE trained on each recovered reward (same policy family, from theta = 0), batched over runs: run r's
# reward is phi(x)' omega_r (hcgl_torchrl.learners.LinearReward).
imitator:
  iterations: 80
  n_episodes: 10
  std: 0.05
  eps: 0.01
# Second-order constraints of SOME-IRL (orig eps) and the retry of an infeasible one. on_infeasible: relax
# (retry once at the bound ref + relax_fraction * (lowest - ref): ref = 0 when the lowest reachable value is
# negative, else the value at the unconstrained optimum -- no tile reward makes the estimated Hessian negative
# definite here, docs/irl_ship.md) | skip (count as failed) | raise.
# hessian.solver: cuts (cutting planes, irl/phase2/hessian_cuts.py: the cvxpy SDP of irl/phase2/solvers.py
# builds a 108 x 108 cone over the policy parameters, too large in memory and time here) or sdp.
constraints:
  hessian:
    eps: 0.05
    solver: cuts
    # cuts: its loops stop on iterations and tolerances only, so the answer is the same on any machine.
    # max_iter: cutting-plane QPs (a reachable bound not met by then is an error, retried per on_infeasible
    # and reported in status); lp_max_iter: iterations of the feasibility LP (at the cap its best iterate is
    # used, reported in status); tol: how far above the bound lambda_max may end.
    max_iter: 200
    lp_max_iter: 300
    tol: 1.0e-6
    # a safety net, not a stopping rule: a loop still running after this many seconds raises an error
    # naming this key (raise it on a slow machine; it never changes an answer)
    time_limit_s: 600
  curvature:
    eps: 0.025
    # one SLSQP run of at most max_iter iterations from the best feasible point on the segments from the
    # unconstrained optimum to the vertices (irl/phase2/curvature.py); status says how the bound was met
    # (slsqp / segment) and whether the cap was reached
    max_iter: 200
  on_infeasible: relax
  relax_fraction: 0.5
# CSI / SCIRL: uniform action bins over [-pi/12, pi/12], the large-margin classifier's L2 weight and
# Pegasos subgradient steps, CSI's ridge of the reward regression (1e-5 orig ReLe), and the expert-only
# heuristics of the papers (CSI: r_min samples for the other actions; SCIRL: mu(s, a) = gamma mu(s, a_E)).
classifiers:
  bins: 10
  lam: 1.0e-3
  iterations: 300
  ridge: 1.0e-5
  heuristic: true
# Fig. 5.13: these SOME-IRL variants again with 20x20 RBF reward features at the largest count ([]: skip).
rbf_variant:
  methods: [some_irl, some_irl_hessian, some_irl_curvature]
# Optionally SOME-IRL works only on the policy parameters the demonstrations excite: sum_t f_p(x_t)^2 >=
# tol * max (an RBF never visited leaves the return flat along its parameter and the Hessian singular).
# 0 (default, the thesis): all 108.  A positive tol such as 1e-3 keeps a small subset (how many, and the
# effect: docs/irl_ship.md, "SOME-IRL with 108 policy parameters").
policy_excitation_tol: 0.0
# Pre-processing of SOME-IRL (orig), as in irl/lqr.yaml.
drop:
  constant_tol: 1.0e-4
  unseen_tol: 1.0e-6
# Write the largest data set (repetition 0) to <run dir>/transitions (irl.data.Demonstrations.from_buffer).
save_demonstrations: true
