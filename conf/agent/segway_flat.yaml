# Flat black-box baseline of thesis §4.3.2: the Fig. 4.5 policy composed into one deterministic
# policy of theta = [k_H, k_1, k_2, k_3]:  u = |k_1| (alpha - |k_H| s) + |k_2| d_alpha + |k_3| d_beta.
# The learner is chosen by the learner group (learner=rwr|reps); only its name is read: the Segway
# settings are here, not in conf/learner/ (whose sigma/beta/eps are the ship-steering ones).
_target_: hcgl_torchrl.experiments.segway.flat_agent
learner: ${learner.name}
gamma: 0.99
# Variance of the RWR/REPS weighted fit: true: Z = sum w - sum w^2 / sum w *(orig, MushroomRL), which
# keeps exploring when one episode carries most of the weight; false: maximum likelihood, Z = sum w.
unbiased: true
# theta ~ N(mu, sigma^2 I_4) per episode, from the null vector.
mu: 0.0
sigma: 2.0
# Update every this many episodes (the low level's schedule; the thesis gives none for flat).
fit_every: 25
# RWR temperature / REPS KL bound.
beta: 2.0e-3
eps: 5.0e-2
