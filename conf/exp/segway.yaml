# @package _global_
# Thesis §4.3.2 Segway, HCGL (Fig. 4.5): pair=rwr_rwr (default) | reps_rwr picks the learners of
# C_H / C_L (conf/pair/).  25 epochs x 100 train + 100 eval episodes *(orig)*; C_H frozen (no
# updates, still exploring around its initial gain) for training epochs 1 and 2.
defaults:
  - /pair: rwr_rwr
  - override /env: segway
  - override /agent: segway_hcgl
exp: segway_${agent.high.learner}_${agent.low.learner}
runs: 10
# 25 envs per run: with 1500-step episodes all 25 end together, so each C_L update (every 25
# episodes) uses 25 episodes of one distribution and the next 25 use the updated one, exactly as the
# original's one sequential env (more envs would give several updates from one distribution, of which
# only the last counts).  The cost of a control cycle barely depends on R x E, so runs are cheap.
envs_per_run: 25
trainer:
  epochs: 25
  train_episodes: 100
  eval_episodes: 100
  # short collector batches: while episodes last ~8 steps (falls), a 100-step batch would run ~3x
  # the 100 training episodes of the protocol before the phase can end
  steps_per_batch: 25
  # block -> number of first training epochs without learning
  freeze:
    C_H: 2
