# @package _global_
# MAP against MLE phase 1 on the same trajectories (thesis §5.2.2, Fig. 5.5/5.6 claim), docs/irl_unknown_policy.md:
# the true (diagonal) policy model, where the thesis's settings leave MAP = MLE to ~1e-3, and the
# over-expressive polynomial models without PCA, where the prior keeps the few-trajectory fits well posed.
defaults:
  - /irl: unknown_policy
name: irl_lqr_map_vs_mle
irl:
  methods: [some_irl_mle, some_irl_map]
  policies: [diagonal, 1, 2]
  pca: [null]
