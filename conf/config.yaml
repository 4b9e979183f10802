# hcgl_torchrl: every experiment is `python train.py +exp=<name>` (or, from a folder of your own,
# `python -m hcgl_torchrl.train --config-dir ./conf +exp=<name>`, docs/train.md); any field below can
# be overridden on the command line (`runs=5 trainer.epochs=3`).  Types and ranges of these keys:
# hcgl_torchrl.config.schema (RunConfig); an agent's settings and defaults are dataclasses of its
# experiment module (docs/train.md, "Config keys and their checks"); `--cfg job` shows every key.
defaults:
  - env: ship_steering_small
  - agent: ship_steering_fixed
  - learner: gpomdp
  - logger: csv
  - _self_

# Name of the experiment: the exp/ files set it; names the output folder (outputs/<name>/...).
name: default
# Seed of every generator (envs, policies, learners): the same seed gives the same result.
seed: 0
# R: independent runs in one process (replicas of the whole agent, each with its own parameters and data).
runs: 4
# E: parallel environments per run.
envs_per_run: 10
# Discount of J (the evaluation return): null takes the env's `gamma` attribute; a number in (0, 1]
# overrides it (needed for an env without one, e.g. a gymnasium env).
gamma: null
# The env key(s) the graph's STATE interface reads: one key, a nested key written with dots
# (`agent.pos` is the tensordict key ("agent", "pos")), or a list of keys ([pixels, agent.pos]).
observation_key: observation
# Floating dtype of the simulation: null keeps the env's default (float64 for ship steering).
dtype: null
# Where the env, the agent (policies, learners, replay buffers) and their random draws run: cpu, cuda,
# cuda:N or mps (docs/device.md). A device this machine lacks stops the run with a one-line error.
device: cpu
# torch intra-op threads; 1 by default: element-wise work on a few thousand envs does not gain from more,
# and extra threads on busy cores slow it down (compare: python -m bench.envs --threads N).
threads: 1
# Path of an earlier run directory to continue from its last checkpoint (null: a fresh run). The run
# continues as its config.yaml says: other overrides are refused, except threads, progress, device,
# resume_epoch.
resume: null
# With resume: the epoch whose checkpoint (checkpoints/epoch_NNNN.pt) to continue from; null: the last.
resume_epoch: null
# Show a progress bar over epochs.
progress: true
# Runs sharded over jobs (docs/cluster.md): this job runs runs / count of the runs, seeded
# seed + index * 1000000; sweep `-m shard.count=K shard.index=0,...,K-1` and join the K run
# directories with `python -m hcgl_torchrl.runtime.merge`.  count 1: the plain run.
shard:
  index: 0
  count: 1

trainer:
  # Epochs after the initial evaluation (epoch 0).
  epochs: 3
  # Training episodes per run and epoch (learning on).
  train_episodes: 20
  # Evaluation episodes per run and epoch (learning off); J and L are their means.
  eval_episodes: 10
  # T: control cycles per collector batch (each batch is [R, E, T]).
  steps_per_batch: 100
  # Train in synchronous waves (docs/train.md): each run's environments run one episode each, idle
  # until all have ended, and restart together after the learners' update -- the original's one
  # environment per run, with E of them in parallel. Costs the longest episode of every wave.
  synchronous: false
  # Idle after quota (docs/train.md): in training, once a run has started its train_episodes
  # episodes, each of its environments idles when its episode ends (state frozen, reward 0, root key
  # wave_idle true) until the phase ends, so every run learns from exactly its first train_episodes
  # started episodes. Idle environments are masked, not skipped: they still cost a step each.
  idle_after_quota: false
  # Safety bound on collector batches per phase (raises a clear error if a phase never ends).
  max_batches_per_phase: 100000
  # Save the last evaluation epoch's transitions as a TensorDict replay buffer (read by irl/).
  save_transitions: true

hydra:
  run:
    # One folder per run: the timestamp, the seed and the process id (two runs started in the same
    # second never share a folder; a fresh run refuses a folder that already holds a run).
    dir: outputs/${name}/${now:%Y-%m-%d_%H-%M-%S}_seed${seed}_${hcgl_pid:}
  sweep:
    dir: multirun/${name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
