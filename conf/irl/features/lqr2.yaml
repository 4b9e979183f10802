# Reward features of the 2-D LQR IRL family for `python -m irl.cli --features ...`:
# phi_k = -x'Q_k x - u'R_k u (thesis §5.6.1).
_target_: irl.experiments.lqr.LQRFeatures
dim: 2
