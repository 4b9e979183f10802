# Reward features of C_L in examples/pendulum_irl.py for `python -m irl.cli --features ...`:
# phi(x) = [-angle error^2, -angular velocity^2] of C_L's input (the state before the transition, so
# --next-obs-key is not read by these features).
_target_: pendulum_irl.TrackingFeatures
