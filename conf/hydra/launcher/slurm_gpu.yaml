# @package hydra.launcher
# `-m hydra/launcher=slurm_gpu hydra.launcher.partition=<yours>`: each job of the sweep on one GPU of a
# SLURM job array (docs/cluster.md); pair it with the run's device key where the code has one.
# Every key can be overridden on the command line (hydra.launcher.<key>=...).
defaults:
  - submitit_slurm
  - _self_
# SLURM partition of the GPU nodes (sbatch --partition); null: the cluster's default partition.
partition: null
# CPUs per job (sbatch --cpus-per-task): the env and the collector's loop run on the CPU side.
cpus_per_task: 4
# GPUs per job (sbatch --gpus-per-node).
gpus_per_node: 1
tasks_per_node: 1
nodes: 1
# Memory per job in GB (sbatch --mem).
mem_gb: 32
# Time limit per job in minutes (sbatch --time); a job past it is killed: resume it with resume=<run dir>.
timeout_min: 240
# At most this many jobs of the array run at once (sbatch --array=...%N).
array_parallelism: 8
# SLURM job name and account (sbatch --job-name / --account); null: the defaults.
name: ${hydra.job.name}
account: null
# Folder of submitit's own files (each job's pickled call, sbatch script, stdout/stderr logs, result).
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
