# @package _global_
# HCGL Segway pair (thesis §4.3.2): RWR on both levels, beta_high = 1e-2, beta_low = 2e-3.
# Chosen with `pair=rwr_rwr|reps_rwr` in +exp=segway; merged into conf/agent/segway_hcgl.yaml.
agent:
  high:
    learner: rwr
    # temperature of the exponential reward transformation
    beta: 1.0e-2
  low:
    learner: rwr
    beta: 2.0e-3
