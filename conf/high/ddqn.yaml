# C_H with the Double DQN target; everything else as high=dqn.
defaults:
  - dqn
  - _self_
name: ddqn
double: true
