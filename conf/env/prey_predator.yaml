# Prey-predator (thesis Appendix A.5, REFERENCE §2): horizon 500, gamma 0.99, float32 by default.
_target_: envs.PreyPredatorEnv
