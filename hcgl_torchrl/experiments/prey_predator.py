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

import torch

from ..blocks import ControlBlock, FunctionBlock, HoldBlock, RewardAccumulator
from ..graph import ACTION, REWARD, STATE, ControlGraph

__all__ = ["N_DIRECTIONS", "GO_TO_PREY", "positions", "setpoint", "target_errors", "low_reward",
           "prey_predator_graph", "FollowPrey", "FOURIER_BOUNDS", "hcgl_agent", "follow_agent",
           "DEFAULT_HIGH", "DEFAULT_LOW"]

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


DEFAULT_HIGH = {
    "double": False, "hidden": [300, 300], "lr": 1e-3, "optimizer": "rmsprop",
    "optimizer_kwargs": {"centered": True}, "loss_function": "smooth_l1", "batch_size": 500,
    "initial_size": 5000, "max_size": 100_000, "target_update": 200, "gamma": 0.99 ** 10,
    "decisions_per_update": 1.0, "max_updates_per_observe": None, "storage": "tensor",
    "temperature": {"scale": 1.0, "exponent": 0.2},
}
"""C_H settings (REFERENCE §3 prey-predator; centred RMSprop *(orig)*).  ``decisions_per_update`` 1 is
the original's schedule (one gradient step per decision); ``conf/high/dqn.yaml`` uses 10, 4x cheaper
in CPU per epoch (docs/prey_predator.md, "Cost")."""

DEFAULT_LOW = {"sigma": 1.0, "eps": 2e-2, "fit_every": 10, "horizon": 10, "max_frequency": 10,
               "fourier_bounds": "orig", "learn_std": True}
"""C_L settings *(orig)*: ``fourier_bounds="orig"``, and the original's sigma 0.1 (the thesis: 0.25) and
eps 2e-4, which are in its per-step action units (``[v dt, omega dt]``): ``sigma=1.0``, ``eps=2e-2`` in
the m/s and rad/s actions used here (the parameters are ``1/dt`` times larger, the step's norm
``sqrt(eps)`` with them).  Until 2026-12-18 the defaults were sigma 0.25, eps 2e-4 (read in m/s) and
``fourier_bounds="thesis"``."""

FOURIER_BOUNDS = ("thesis", "orig")
"""C_L's Fourier-basis normalisation: ``"thesis"`` maps heading error ``[-pi, pi]`` and distance
``[0, 10 sqrt 2]`` each to ``[0, 1]``; ``"orig"`` is what the original code did: it passed
``(distance, heading error)`` to a basis laid out for ``(heading error, distance)``, so the heading
error is normalised with the distance's range and the distance with the heading error's."""


def _low_level(runs: int, seed: int, lo: dict, gamma: float):
    from ..features import FourierBasis
    from ..learners import GPOMDP, AdaptiveStep
    from ..policies import DiagonalGaussianPolicy, GaussianPolicy

    # (heading error, distance): the distance spans the field's diagonal *(orig)*
    rho_max = math.hypot(10.0, 10.0)
    low, high = [-math.pi, 0.0], [math.pi, rho_max]
    if lo["fourier_bounds"] not in FOURIER_BOUNDS:
        raise ValueError(f"prey-predator C_L: fourier_bounds must be one of {FOURIER_BOUNDS}, got "
                         f"{lo['fourier_bounds']!r} (set agent.low.fourier_bounds)")
    if lo["fourier_bounds"] == "orig":   # each input normalised with the other's range *(orig)*
        low, high = low[::-1], high[::-1]
    basis = FourierBasis.generate(low, high, lo["max_frequency"])
    if not isinstance(lo["learn_std"], bool):
        raise ValueError(f"prey-predator C_L: learn_std must be true or false, got {lo['learn_std']!r} "
                         f"(set agent.low.learn_std)")
    # the thesis's "diagonal Gaussian policy" learns its std (§3.7); learn_std=False keeps it fixed
    cls = DiagonalGaussianPolicy if lo["learn_std"] else GaussianPolicy
    policy = cls(2, 2, std=lo["sigma"], n_runs=runs, features=basis, n_features=basis.n_features, seed=seed)
    learner = GPOMDP(policy, n_episodes=lo["fit_every"], step=AdaptiveStep(lo["eps"]), gamma=gamma)
    return policy, learner


def hcgl_agent(runs: int = 1, seed: int = 0, *, high: dict | None = None, low: dict | None = None,
               gamma: float = 0.99) -> ControlGraph:
    """The HCGL agent of thesis §4.3.3 on Fig. 4.7 (settings of REFERENCE §3 "Prey-predator").

    ``high``: :data:`DEFAULT_HIGH` overrides (``double`` for Double DQN; any
    :class:`~hcgl_torchrl.value.DQNConfig` field; ``temperature``: ``tau(t) = scale * t^(-exponent)``
    with ``t`` the run's decisions; ``name`` is ignored).  ``low``: :data:`DEFAULT_LOW` overrides
    (``sigma`` initial std of both action components, ``eps`` adaptive step, ``fit_every`` induced
    episodes per update, ``horizon`` steps per induced episode, ``max_frequency`` of the Fourier
    basis, ``fourier_bounds`` one of :data:`FOURIER_BOUNDS`, ``learn_std`` False for a fixed std).
    ``gamma``: C_L's discount (the environment's).
    """
    from ..value import BoltzmannModule, DQNLearner, Power

    h = {**DEFAULT_HIGH, **(high or {})}
    h.pop("name", None)
    temp = {**DEFAULT_HIGH["temperature"], **(h.pop("temperature") or {})}
    lo = {**DEFAULT_LOW, **(low or {})}
    explore = BoltzmannModule(Power(scale=float(temp["scale"]), exponent=float(temp["exponent"])), n_runs=runs,
                              seed=seed + 104729)
    h["hidden"] = tuple(h["hidden"])
    h["optimizer_kwargs"] = dict(h["optimizer_kwargs"] or {})
    h["decisions_per_update"] = float(h["decisions_per_update"])
    dqn = DQNLearner(4, N_DIRECTIONS + 1, n_runs=runs, target="mdp", exploration=explore, seed=seed, **h)
    low_policy, low_learner = _low_level(runs, seed + 7919, lo, gamma)
    return prey_predator_graph(dqn.policy, low_policy, dqn, low_learner, low_horizon=lo["horizon"])


def follow_agent(runs: int = 1, seed: int = 0, *, low: dict | None = None, gamma: float = 0.99) -> ControlGraph:
    """The "always follow the prey" baseline (§4.3.3): the same graph with C_H fixed to action 8
    (no learner), C_L learning as in :func:`hcgl_agent`."""
    lo = {**DEFAULT_LOW, **(low or {})}
    low_policy, low_learner = _low_level(runs, seed + 7919, lo, gamma)
    return prey_predator_graph(FollowPrey(), low_policy, None, low_learner, low_horizon=lo["horizon"])
