# PGPE, deterministic linear policy, diagonal Gaussian over its parameters.
name: pgpe
sigma: 0.4
eps: 1.5
fit_every: 20
