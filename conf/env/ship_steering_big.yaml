# Ship steering, big field (Table A.2): start uniform over the field.
_target_: envs.ShipSteeringEnv
preset: big
