# Episodic REPS with KL bound eps.
name: reps
sigma: 0.4
eps: 1.0
fit_every: 20
