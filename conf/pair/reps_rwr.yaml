# @package _global_
# HCGL Segway pair (thesis §4.3.2): REPS on the high level (KL bound eps_high = 5e-2), RWR on the
# low level (beta_low = 2e-3).  Chosen with `pair=reps_rwr` in +exp=segway.
agent:
  high:
    learner: reps
    # KL bound of each REPS update
    eps: 5.0e-2
  low:
    learner: rwr
    beta: 2.0e-3
