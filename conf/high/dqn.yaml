# C_H of the prey-predator HCGL agent (thesis §4.3.3, REFERENCE §3): DQN over 9 actions
# (8 set-points 1 m around the held position, 8 = go to the prey), Boltzmann exploration.
# Every field but `name` and `temperature` is a hcgl_torchrl.value.DQNConfig field.
name: dqn
# Double DQN target (online argmax, target value): high=ddqn.
double: false
# Q-network 4 -> 300 -> 300 -> 9, ReLU.
hidden: [300, 300]
lr: 1.0e-3
# RMSprop, centred as the original code.
optimizer: rmsprop
optimizer_kwargs: {centered: true}
loss_function: smooth_l1
batch_size: 500
# Warm-up: no update until every run holds this many transitions.
initial_size: 5000
max_size: 100000
# Gradient steps between two copies online -> target.
target_update: 200
# MDP approximation of §4.3.3: mean reward per low-level episode, discount 0.99^10.
gamma: 0.9043820750088044
# New decisions per gradient step (per run). 1 is the faithful schedule (one update per high-level
# decision, as the original); the default 10 does 10x fewer updates: the faithful epoch took 4x the
# CPU of this one (433 s vs 107 s for epochs 0-1, one run) and the faithful full experiment would need
# ~2.7 h of CPU in all (docs/prey_predator.md, "Cost"), while epoch-1 J was no worse (-378 vs -417, one seed).
decisions_per_update: 10
# Boltzmann temperature tau(t) = scale * t^(-exponent), t = this run's decisions (thesis: t^(-1/5)).
temperature: {scale: 1.0, exponent: 0.2}
