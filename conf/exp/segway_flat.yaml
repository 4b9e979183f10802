# @package _global_
# Thesis §4.3.2 flat baselines on the Segway: learner=rwr (default) | reps, the composed Fig. 4.5
# policy with sigma 2 (conf/agent/segway_flat.yaml).  25 epochs x 100 train + 100 eval *(orig)*.
defaults:
  - override /env: segway
  - override /agent: segway_flat
  - override /learner: rwr
name: segway_flat_${learner.name}
runs: 10
# 25 envs per run on SegwayPaddedEnv (conf/env/segway.yaml): every episode lasts the horizon (a
# fall is followed by a zero-reward absorbing state), so each run's 25 envs run synchronous waves
# and each update of C_L (every 25 episodes) uses the 25 episodes of one distribution, the next
# wave the updated one -- the original's one sequential env.  The cost of a control cycle barely
# depends on R x E, so runs are cheap.
envs_per_run: 25
trainer:
  epochs: 25
  train_episodes: 100
  eval_episodes: 100
  # a divisor of the 1500-step horizon and the env's wave_quantum (conf/env/segway.yaml): every wave
  # ends at a batch end, so each learner call sees one whole wave and a phase is exactly 4 waves
  steps_per_batch: 100
