# Segway (thesis Appendix A.4, Table A.3): state [s, alpha, d_alpha, d_beta], torque u in [-5, 5]
# held for dt seconds, r = -x'diag(10, 3, 0.1, 0.1)x, -10000 on a fall (|alpha| > pi/2) or out of
# the field (|s| > 2), horizon 1500, gamma 0.99.
# Other SegwayParams fields can be added on the command line (+env.wrap_alpha=true).
_target_: envs.SegwayEnv
# Control period: 0.02 s (thesis text); 0.01 s *(orig code, Table A.3)*.
dt: 0.02
# thesis: [-1, pi/8, 0, 0] | orig: alpha = -pi/8 | random: alpha ~ U[-pi/4, pi/4] *(orig option)*
start: thesis
