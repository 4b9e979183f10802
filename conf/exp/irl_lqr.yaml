# @package _global_
# Thesis §5.6.1 (Fig. 5.3-5.6): SOME-IRL vs GIRL with the exact policy, and MLE vs MAP with stochastic
# experts, on the 2-D and 3-D LQR; 20 repetitions per N in {10, ..., 1000}.  Writes summary.json and the
# figures into the run directory.  Tiny run: irl.counts=[10,20] irl.repetitions=2 irl.dims=[2].
defaults:
  - /irl: lqr
name: irl_lqr
