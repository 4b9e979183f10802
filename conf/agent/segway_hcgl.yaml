# The HCGL agent of thesis Fig. 4.5 (§4.3.2, the original code's settings).  The learners
# (`learner: rwr|reps` with `beta|eps` under high/low) come from the pair group, pair=rwr_rwr|reps_rwr
# (conf/pair/, default rwr_rwr, set by conf/exp/segway.yaml).
# C_H: alpha_ref = |k_H| * s;  phi = [alpha - alpha_ref, d_alpha, d_beta];
# C_L: u = |k_1| (alpha - alpha_ref) + |k_2| d_alpha + |k_3| d_beta.  No alarms: both decide every step.
# Settings and defaults: hcgl_torchrl.experiments.segway.SegwayHigh (agent.high.*), SegwayLow
# (agent.low.*), SegwayLowReward (agent.low_reward.*) and hcgl_agent's gamma and unbiased (the
# RWR/REPS weighted fit's variance: true: Z = sum w - sum w^2 / sum w *(orig, MushroomRL)*).
defaults:
  - /hcgl_schema/agent/segway_hcgl@_here_
  - _self_
_target_: hcgl_torchrl.experiments.segway.hcgl_agent
