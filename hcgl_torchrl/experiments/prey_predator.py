"""The prey-predator control graph of thesis Fig. 4.7 (§4.3.3).

phi1 gives C_H the positions of the predator and the prey; C_H (DQN or Double DQN, Boltzmann
exploration with temperature ``tau(t) = t^(-1/5)``) picks one of 9 actions: 0..7 a set-point 1 m
around the position held by H in direction ``2 pi a / 8 - pi``, or 8 "go to the prey"; H latches
phi1's output whenever C_H decides (both listen to C_L's alarm); phi2 turns the action into a target
position; e computes the predator's (heading error, distance) to the target; C_L (GPOMDP, a diagonal
Gaussian linear in a Fourier basis of max frequency 10 over e) outputs the predator's ``[v, omega]``
(the environment clips it to its box); C_L's induced episodes last 10 steps and it is rewarded by
R_L = cos(heading error) - distance; C_H is rewarded by R_bar, the mean environment reward since its
decision (reset on C_L's alarm), and treats its problem as an MDP with the adjusted discount
0.99^10.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from ..blocks import ControlBlock, FunctionBlock, HoldBlock, RewardAccumulator
from ..config.fields import coerce, setting
from ..graph import ACTION, REWARD, STATE, ControlGraph

__all__ = ["N_DIRECTIONS", "GO_TO_PREY", "positions", "setpoint", "target_errors", "low_reward",
           "prey_predator_graph", "FollowPrey", "FOURIER_BOUNDS", "hcgl_agent", "follow_agent",
           "PreyHigh", "PreyLow", "Temperature"]

N_DIRECTIONS = 8
"""Set-points around the held position (C_H's actions 0..7)."""
GO_TO_PREY = N_DIRECTIONS
"""C_H's last action (index 8): the target is the prey's current position."""
RADIUS = 1.0
"""Distance of the 8 set-points from the held position (m)."""


def positions(state: torch.Tensor) -> torch.Tensor:
    """phi1: ``[x_pred, y_pred, x_prey, y_prey]`` from the state ``[x_pred, y_pred, th_pred, x_prey,
    y_prey, th_prey]``."""
    return torch.cat([state[..., 0:2], state[..., 3:5]], dim=-1)


def setpoint(action: torch.Tensor, held: torch.Tensor, pos: torch.Tensor, radius: float = RADIUS) -> torch.Tensor:
    """phi2: C_H's action index -> the target position ``[x, y]``.

    ``held`` is H's output (phi1 latched at C_H's decision: its first two entries are the predator's
    position there), ``pos`` phi1 now.  Action ``a < 8``: ``held_pred + radius (cos t_a, sin t_a)`` with
    ``t_a = 2 pi a / 8 - pi`` *(orig: a = 0 points to -x, 2 to -y, 4 to +x, 6 to +y)*; ``a = 8``: the
    prey's current position (so the target moves with the prey)."""
    a = action[..., 0:1].round()
    theta = (2 * math.pi / N_DIRECTIONS) * a - math.pi
    around = held[..., 0:2] + radius * torch.cat([torch.cos(theta), torch.sin(theta)], dim=-1)
    return torch.where(a >= GO_TO_PREY, pos[..., 2:4], around)


def target_errors(state: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """e: ``[heading error, distance]`` of the predator w.r.t. the target; the predator moves by
    ``(v cos theta, v sin theta)`` (A.5, orientation w.r.t. the x axis), the error is wrapped to
    ``[-pi, pi)``."""
    dx = target[..., 0:1] - state[..., 0:1]
    dy = target[..., 1:2] - state[..., 1:2]
    err = torch.remainder(torch.atan2(dy, dx) - state[..., 2:3] + math.pi, 2 * math.pi) - math.pi
    return torch.cat([err, torch.sqrt(dx * dx + dy * dy)], dim=-1)


def low_reward(e: torch.Tensor) -> torch.Tensor:
    """R_L = ``cos(dtheta) - rho`` with ``rho`` the distance to the target *(orig)*."""
    return torch.cos(e[..., 0:1]) - e[..., 1:2]


def prey_predator_graph(high_policy, low_policy, high_learner=None, low_learner=None, *,
                        low_horizon: int = 10) -> ControlGraph:
    """Fig. 4.7 as a :class:`ControlGraph` (not yet compiled)."""
    g = ControlGraph()
    g.add("phi1", FunctionBlock(positions, out_dim=4))
    g.add("C_H", ControlBlock(high_policy, learner=high_learner, in_dim=4, out_dim=1))
    g.add("H", HoldBlock())
    g.add("phi2", FunctionBlock(setpoint, out_dim=2, split_inputs=True))
    g.add("e", FunctionBlock(target_errors, out_dim=2, split_inputs=True))
    g.add("C_L", ControlBlock(low_policy, learner=low_learner, horizon=low_horizon))
    g.add("R_L", FunctionBlock(low_reward, out_dim=1))
    g.add("R_bar", RewardAccumulator("mean"))

    g.data(STATE, "phi1").data("phi1", "C_H")
    g.data("phi1", "H").alarm("C_L", "H")
    g.data("C_H", "phi2").data("H", "phi2").data("phi1", "phi2")
    g.data(STATE, "e").data("phi2", "e").data("e", "C_L").data("C_L", ACTION)
    g.data("e", "R_L").reward("R_L", "C_L")
    g.data(REWARD, "R_bar").alarm("C_L", "R_bar").reward("R_bar", "C_H")
    g.alarm("C_L", "C_H")
    return g


class FollowPrey(torch.nn.Module):
    """C_H of the "always follow the prey" baseline: the action 8 at every decision."""

    def __init__(self):
        super().__init__()
        self.in_dim, self.out_dim = 4, 1

    def forward(self, x):
        return torch.full((*x.shape[:-1], 1), float(GO_TO_PREY), dtype=x.dtype, device=x.device)


FOURIER_BOUNDS = ("thesis", "orig")
"""C_L's Fourier-basis normalisation: ``"thesis"`` maps heading error ``[-pi, pi]`` and distance
``[0, 10 sqrt 2]`` each to ``[0, 1]``; ``"orig"`` is what the original code did: it passed
``(distance, heading error)`` to a basis laid out for ``(heading error, distance)``, so the heading
error is normalised with the distance's range and the distance with the heading error's."""


@dataclass
class Temperature:
    """Boltzmann temperature ``tau(t) = scale * t^(-exponent)``, ``t`` the run's decisions (thesis: ``t^(-1/5)``)."""
    scale: float = setting(1.0, gt=0, help="tau at the first decision")
    exponent: float = setting(0.2, ge=0, help="decay exponent of tau")


@dataclass
class PreyHigh:
    """C_H of the prey-predator HCGL agent (thesis §4.3.3, the original code's settings; ``high=dqn|ddqn``,
    ``agent.high.*``): DQN over 9 actions (8 set-points 1 m around the held position, 8 = go to the
    prey), Boltzmann exploration, the MDP target with the adjusted discount.  The fields but ``name``
    and ``temperature`` are :class:`~hcgl_torchrl.value.DQNConfig`'s, with this experiment's defaults."""
    name: str = setting("dqn", help="the high group's name (dqn | ddqn), read by the experiment's name only")
    double: bool = setting(False, help="Double DQN target (online argmax, target value): high=ddqn")
    hidden: list[int] = setting([300, 300], ge=1, help="hidden layers of the Q-network 4 -> ... -> 9, ReLU")
    lr: float = setting(1e-3, gt=0, help="learning rate")
    optimizer: str = setting("rmsprop", choices=("rmsprop", "adam", "sgd"), help="RMSprop, centred as the original")
    optimizer_kwargs: dict = setting({"centered": True}, help="extra keyword arguments of the optimiser")
    loss_function: str = setting("smooth_l1", choices=("smooth_l1", "l2", "l1"), help="DQNLoss distance")
    batch_size: int = setting(500, ge=1, help="transitions per update per run")
    initial_size: int = setting(5000, ge=1, help="warm-up: no update until every run holds this many transitions")
    max_size: int = setting(100_000, ge=1, help="replay capacity per run")
    target_update: int = setting(200, ge=1, help="gradient steps between two copies online -> target")
    gamma: float = setting(0.99 ** 10, gt=0, le=1,
                           help="MDP approximation of §4.3.3: mean reward per low-level episode, discount 0.99^10")
    decisions_per_update: float = setting(
        10.0, gt=0, help="new decisions per gradient step (per run); 1 is the original's schedule, 10 (the default) "
                         "does 10x fewer updates and so costs much less CPU per epoch (docs/prey_predator.md, 'Cost')")
    max_updates_per_observe: int | None = setting(None, ge=1, help="cap on the gradient steps of one observe call")
    storage: str = setting("tensor", choices=("tensor", "memmap"), help="replay storage: RAM or disk")
    temperature: Temperature = setting(default_factory=Temperature, help="Boltzmann temperature schedule")


@dataclass
class PreyLow:
    """C_L of the prey-predator agents (thesis §4.3.3, ``agent.low.*``): GPOMDP, diagonal Gaussian linear
    in a Fourier basis over (heading error, distance), output the predator's ``[v, omega]`` in m/s and
    rad/s.  The original code's actions are per-step increments ``[v dt, omega dt]``: its initial std
    0.1 (the thesis: 0.25) and step 2e-4 are sigma 1.0 and eps 2e-2 here (parameters ``1/dt`` = 10x
    larger, the step's norm ``sqrt(eps)`` with them)."""
    sigma: float = setting(1.0, gt=0, help="initial std of both action components")
    eps: float = setting(2e-2, gt=0, help="adaptive (norm-bounded) step of §3.9.1")
    fit_every: int = setting(10, ge=1, help="update after this many induced episodes")
    horizon: int = setting(10, ge=1, help="induced episode length (steps)")
    max_frequency: int = setting(10, ge=0, help="Fourier basis: all frequency vectors in {0..max_frequency}^2")
    fourier_bounds: str = setting("orig", choices=FOURIER_BOUNDS, help="the basis' normalisation (FOURIER_BOUNDS)")
    learn_std: bool = setting(True, help="learn the std (the thesis's diagonal Gaussian, §3.7) or keep it at sigma")


def _low_level(runs: int, seed: int, lo: PreyLow, gamma: float):
    from ..features import FourierBasis
    from ..learners import GPOMDP, AdaptiveStep
    from ..policies import DiagonalGaussianPolicy, GaussianPolicy

    # (heading error, distance): the distance spans the field's diagonal *(orig)*
    rho_max = math.hypot(10.0, 10.0)
    low, high = [-math.pi, 0.0], [math.pi, rho_max]
    if lo.fourier_bounds == "orig":   # each input normalised with the other's range *(orig)*
        low, high = low[::-1], high[::-1]
    basis = FourierBasis.generate(lo.max_frequency, low, high)
    # the thesis's "diagonal Gaussian policy" learns its std (§3.7); learn_std=False keeps it fixed
    cls = DiagonalGaussianPolicy if lo.learn_std else GaussianPolicy
    policy = cls(2, 2, std=lo.sigma, n_runs=runs, features=basis, n_features=basis.n_features, seed=seed)
    learner = GPOMDP(policy, n_episodes=lo.fit_every, step=AdaptiveStep(lo.eps), gamma=gamma)
    return policy, learner


def hcgl_agent(runs: int = 1, seed: int = 0, *, high: PreyHigh | dict | None = None,
               low: PreyLow | dict | None = None, gamma: float = 0.99) -> ControlGraph:
    """The HCGL agent of thesis §4.3.3 on Fig. 4.7 (the original code's settings).

    ``high``: :class:`PreyHigh` (C_H's DQN; ``double`` for Double DQN), ``low``: :class:`PreyLow`
    (C_L's GPOMDP), either as dicts of their fields (unknown keys fail by name).  ``gamma``: C_L's
    discount (the environment's).
    """
    from ..value import BoltzmannModule, DQNLearner, Power

    h = asdict(coerce(PreyHigh, high, "agent.high"))
    lo = coerce(PreyLow, low, "agent.low")
    h.pop("name")
    temp = h.pop("temperature")
    explore = BoltzmannModule(Power(scale=float(temp["scale"]), exponent=float(temp["exponent"])), n_runs=runs,
                              seed=seed + 104729)
    h["hidden"] = tuple(h["hidden"])
    h["optimizer_kwargs"] = dict(h["optimizer_kwargs"] or {})
    h["decisions_per_update"] = float(h["decisions_per_update"])
    dqn = DQNLearner(4, N_DIRECTIONS + 1, n_runs=runs, target="mdp", exploration=explore, seed=seed, **h)
    low_policy, low_learner = _low_level(runs, seed + 7919, lo, gamma)
    return prey_predator_graph(dqn.policy, low_policy, dqn, low_learner, low_horizon=lo.horizon)


def follow_agent(runs: int = 1, seed: int = 0, *, low: PreyLow | dict | None = None,
                 gamma: float = 0.99) -> ControlGraph:
    """The "always follow the prey" baseline (§4.3.3): the same graph with C_H fixed to action 8
    (no learner), C_L learning as in :func:`hcgl_agent`."""
    lo = coerce(PreyLow, low, "agent.low")
    low_policy, low_learner = _low_level(runs, seed + 7919, lo, gamma)
    return prey_predator_graph(FollowPrey(), low_policy, None, low_learner, low_horizon=lo.horizon)
