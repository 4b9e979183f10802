# @package hydra.sweeper
# `-m hydra/sweeper=optuna_max_j 'agent.high.eps=tag(log, interval(1, 100))' ...`: Optuna's TPE search
# over the swept keys, maximising what each job returns: the final evaluation's J averaged over its
# runs (train.py's return value; docs/cluster.md, "Hyperparameter search").
defaults:
  - optuna
  - _self_
direction: maximize
# Name of the Optuna study (and of its results file's entry).
study_name: ${name}
# Trials in all, and trials launched together (by the launcher: basic runs them one after another,
# hydra/launcher=joblib or local runs n_jobs at once).
n_trials: 20
n_jobs: 1
# null: an in-memory study; a database URL (sqlite:///study.db) keeps it across commands.
storage: null
sampler:
  # The TPE sampler's own seed: the same seed and the same trial results give the same trials.
  seed: 0
