# @package hydra.launcher
# `-m hydra/launcher=slurm_cpu hydra.launcher.partition=<yours>`: each job of the sweep as one task of
# a SLURM job array on CPU nodes (docs/cluster.md).  Every key can be overridden on the command line
# (hydra.launcher.<key>=...); `--cfg hydra -p hydra.launcher` prints them all.
defaults:
  - submitit_slurm
  - _self_
# SLURM partition (sbatch --partition); null: the cluster's default partition.
partition: null
# CPUs per job (sbatch --cpus-per-task); set `threads` to the same number to use them.
cpus_per_task: 1
# No GPU.
gpus_per_node: 0
tasks_per_node: 1
nodes: 1
# Memory per job in GB (sbatch --mem).
mem_gb: 8
# Time limit per job in minutes (sbatch --time); a job past it is killed: resume it with resume=<run dir>.
timeout_min: 240
# At most this many jobs of the array run at once (sbatch --array=...%N).
array_parallelism: 64
# SLURM job name and account (sbatch --job-name / --account); null: the defaults.
name: ${hydra.job.name}
account: null
# Folder of submitit's own files (each job's pickled call, sbatch script, stdout/stderr logs, result).
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
