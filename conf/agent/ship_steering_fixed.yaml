# Fig. 4.1 graph with fixed (non-learning) policies: a smoke/benchmark agent, not a thesis experiment.
_target_: hcgl_torchrl.experiments.ship_steering.fixed_agent
# Mean and std of the set-points C_H draws.
mu: [75.0, 75.0]
sigma: [40.0, 40.0]
# Gain of C_L's proportional heading controller.
k: 1.0
