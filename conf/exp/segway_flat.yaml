# @package _global_
# Thesis §4.3.2 flat baselines on the Segway: learner=rwr (default) | reps, the composed Fig. 4.5
# policy with sigma 2 (conf/agent/segway_flat.yaml).  25 epochs x 100 train + 100 eval *(orig)*.
defaults:
  - override /env: segway
  - override /agent: segway_flat
  - override /learner: rwr
exp: segway_flat_${learner.name}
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
