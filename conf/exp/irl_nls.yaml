# @package _global_
# Thesis §5.6.2 (Fig. 5.8-5.10): plain / Hessian / curvature SOME-IRL and GIRL on the NLS with 5x5 RBF
# reward features.  Tiny run: irl.counts=[20] irl.repetitions=2 irl.imitator.n=[9,9] irl.imitator.rollouts=2.
defaults:
  - /irl: nls
name: irl_nls
