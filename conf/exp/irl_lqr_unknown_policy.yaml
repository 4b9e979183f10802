# @package _global_
# Thesis Fig. 5.7: SOME-IRL (MLE) when the policy model is unknown: polynomial policies of degree 0..3
# with and without PCA, 2-D and 3-D LQR, 20 repetitions per N.  Writes summary.json and
# irl_unknown_policy_*.png into the run directory.  Tiny run: irl.counts=[10,30] irl.repetitions=2 irl.dims=[2].
defaults:
  - /irl: unknown_policy
name: irl_lqr_unknown_policy
