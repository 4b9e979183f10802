# Prey-predator (thesis Appendix A.5, REFERENCE §2): horizon 500, gamma 0.99, float32 by default.
_target_: envs.PreyPredatorEnv
# The prey: "orig" (the original code's controller, the default) or "text" (our reading of A.5's
# text; +wall_turn=back its other reading of the wall rule). envs/prey_predator.py, module docstring.
prey_policy: orig
