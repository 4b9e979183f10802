# Reward features of the 3-D LQR IRL family for `python -m irl.cli --features ...`:
# phi_k = -x'Q_k x - u'R_k u (thesis §5.6.1), data from `python -m irl.experiments.generate lqr --dim 3`.
_target_: irl.experiments.lqr.LQRFeatures
dim: 3
