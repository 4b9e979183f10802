# Prey-predator (thesis Appendix A.5): horizon 500, gamma 0.99, float32 by default.  The prey is the
# original code's controller (prey_policy: orig, the class default) or our reading of A.5's text
# (+env.prey_policy=text; +env.wall_turn=back its other reading of the wall rule).
# envs/prey_predator.py, module docstring.
_target_: envs.PreyPredatorEnv
