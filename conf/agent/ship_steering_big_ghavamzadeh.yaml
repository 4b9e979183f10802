# The Ghavamzadeh baseline of thesis Fig. 4.3 (§4.3.1 "Big environment"): Q(lambda) on a 20x20 tiling
# of (x, y) over 8 directions, a selector over the straight / diagonal subtask controllers (GPOMDP), a
# hold of the subtask start and the roto-translation into the subtask frame.  Settings and defaults:
# hcgl_torchrl.experiments.ghavamzadeh.GhavamzadehHigh (agent.high.*) / GhavamzadehLow (agent.low.*);
# see that module for every interpretation.
defaults:
  - /hcgl_schema/agent/ghavamzadeh@_here_
  - _self_
_target_: hcgl_torchrl.experiments.ghavamzadeh.ghavamzadeh_agent
# Q(lambda) keeps one eligibility trace per environment.
n_envs: ${envs_per_run}
