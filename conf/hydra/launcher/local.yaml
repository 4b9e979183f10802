# @package hydra.launcher
# `-m hydra/launcher=local`: every job of the sweep as its own process on this machine, started at
# once (submitit's local executor; docs/cluster.md).  Each job runs with `threads` torch threads
# (1 by default): on a machine of N cores, sweep at most N jobs at a time.
defaults:
  - submitit_local
  - _self_
# Minutes after which a job is killed.
timeout_min: 60
# CPUs, GPUs and memory (GB) each job asks for (informative locally: nothing is reserved).
cpus_per_task: 1
gpus_per_node: 0
mem_gb: 4
# Folder of submitit's own files (each job's pickled call, stdout/stderr logs, result).
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
