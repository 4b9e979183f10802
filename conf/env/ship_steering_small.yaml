# Ship steering, small field (thesis Appendix A.3, Table A.1): n = 3 sub-steps, r_out = -100.
_target_: envs.ShipSteeringEnv
# small | big | difficult
preset: small
