# Flat black-box baseline of thesis §4.3.2: the Fig. 4.5 policy composed into one deterministic
# policy of theta = [k_H, k_1, k_2, k_3]:  u = |k_1| (alpha - |k_H| s) + |k_2| d_alpha + |k_3| d_beta.
# The learner is chosen by the learner group (learner=rwr|reps); only its name is read: the Segway
# settings (theta ~ N(mu, sigma^2 I_4), fit_every, beta, eps, gamma, unbiased) and their defaults are
# the keyword arguments of hcgl_torchrl.experiments.segway.flat_agent, not conf/learner/'s.
defaults:
  - /hcgl_schema/agent/segway_flat@_here_
  - _self_
_target_: hcgl_torchrl.experiments.segway.flat_agent
learner: ${learner.name}
