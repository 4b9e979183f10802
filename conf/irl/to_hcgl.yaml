# IRL -> HRL on the small ship field (docs/irl_to_hcgl.md, hcgl_torchrl/experiments/irl_to_hcgl.py): expert C_L
# demonstrations with the known reward R_L = cos(heading error), SOME-IRL, then the HCGL agent of
# +exp=ship_steering_small with the recovered reward on C_L's reward edge.  Types and ranges of every
# key: hcgl_torchrl.experiments.irl_to_hcgl.ToHCGLSettings (unknown keys fail by name).
# Which experiment runner reads this group.
experiment: to_hcgl
# (a) The experts: each a Gaussian N(mean, std^2) over C_L's gain k in u = |k| e, k drawn per induced
# episode; all on the plateau of C_L's true return (k >= 0.1; the ramp below it is docs/irl_to_hcgl.md's).
expert_means: [0.15, 0.3, 0.5, 0.75, 1.0]
expert_std: 0.05
# Environments per expert and data set, and control steps recorded in each (one data set per HCGL run).
demo_envs: 4
demo_steps: 1000
# The fixed C_H of the demonstrations: set-points ~ N(mu, sigma^2) (C_H's initial policy in ship small).
setpoint_mu: [75.0, 75.0]
setpoint_sigma: [40.0, 40.0]
# (b) Reward features: Gaussian RBFs of C_L's next heading error, centred on 0, these widths (rad).
widths: [0.125, 0.25, 0.5, 1.0]
# SOME-IRL variant (some_irl | some_irl_hessian | some_irl_curvature), the bound of the second-order
# variants, the discount of the feature returns (C_L's PGPE gamma), the PGPE baseline (optimal |
# component | none) and the feature pre-processing (docs/irl.md).
method: some_irl
eps: 1.0e-3
gamma: 0.99
baseline: optimal
constant_tol: 1.0e-4
unseen_tol: 1.0e-6
# (c) Also train the reference agent on the true R_L (false: only the recovered-reward agent).
train_true: true
