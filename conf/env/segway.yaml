# Segway (thesis Appendix A.4, Table A.3): state [s, alpha, d_alpha, d_beta], torque u in [-5, 5]
# held for dt seconds, r = -x'diag(10, 3, 0.1, 0.1)x, -10000 on a fall (|alpha| > pi/2) or out of
# the field (|s| > 2), horizon 1500, gamma 0.99.
# Other SegwayParams fields can be added on the command line (+env.wrap_alpha=true).
# SegwayPaddedEnv: after a fall the state is absorbing with reward 0 until the horizon (or until every
# env of the batch has fallen), so each run's E = 25 envs run synchronous waves of 25 episodes: the
# original's update batches (returns unchanged; L is always the wave's length, so the true L comes
# from `python -m hcgl_torchrl.experiments.segway <run dir>`; see docs/segway.md).
# env._target_=envs.SegwayEnv ~env.wave_quantum: episodes end at the fall and envs restart at once (the trainer's
# default behaviour, which cuts long episodes at the phase's quota).
_target_: hcgl_torchrl.experiments.segway.SegwayPaddedEnv
# A wave whose envs have all fallen ends at the next multiple of this many steps (a divisor of the
# horizon); the trainer's steps_per_batch must divide it so that every wave ends at a batch end.
wave_quantum: ${trainer.steps_per_batch}
# Control period: 0.02 s (thesis text); 0.01 s *(orig code, Table A.3)*.
dt: 0.02
# thesis: [-1, pi/8, 0, 0] | orig: alpha = -pi/8 | random: alpha ~ U[-pi/4, pi/4] *(orig option)*
start: thesis
