# Reward-weighted regression, exponential transform with temperature beta.
name: rwr
sigma: 0.4
beta: 0.7
fit_every: 20
