# @package _global_
# Thesis §5.6.3 (Fig. 5.12-5.13): SOME-IRL plain / Hessian / curvature vs CSI and SCIRL on the difficult
# ship steering, 20x20 tile reward features.  Tiny run: irl.counts=[4] irl.repetitions=1 irl.horizon=40
# irl.expert.reinforce.iterations=2 irl.imitator.iterations=2 irl.classifiers.iterations=5
# irl.rbf_variant.methods=[some_irl] irl.expert.policy_rbf=[2,2,2,1]
defaults:
  - /irl: ship
name: irl_ship
