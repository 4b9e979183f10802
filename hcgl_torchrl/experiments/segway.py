"""The Segway control graph of thesis Fig. 4.5 (§4.3.2) and its flat black-box baseline.

C_H is a proportional controller on the linear position ``s`` that outputs the angle set-point
``alpha_ref``; phi returns the state without the position, with the angle replaced by its error
w.r.t. the set-point; C_L is a proportional controller on phi's three outputs that gives the wheel
torque.  There are no alarms: both controllers decide at every step and their induced episodes are
the environment's episodes.  C_H is rewarded by the environment reward, C_L by R_L, a quadratic cost
on phi's output with ``M = diag(3, 0.1, 0.1)`` and the fall punishment (-10000).

Both gains are forced positive (``|k|``, as the thesis says), so the error definitions fix which
sign of feedback the controllers can express.  Checked on the environment (the LQR gain of the
linearised system, ``u = -1.80 s + 9.41 alpha + 1.44 d_alpha + 0.22 d_beta``, and closed-loop
rollouts; see docs/segway.md), these conventions make positive gains stabilise:

* ``alpha_ref = |k_H| * s``           (positive u pushes alpha down and the wheel towards s < 0,
  so to bring the Segway from s = -1 to 0 it leans to alpha < 0);
* ``phi = [alpha - alpha_ref, d_alpha, d_beta]``  (error = actual - set-point);
* ``u = |k_1| (alpha - alpha_ref) + |k_2| d_alpha + |k_3| d_beta``.

With ``k_H = 0.19, k_L = (9.4, 1.44, 0.22)`` the Segway balances for the 1500 steps; flipping either
sign makes it leave the field or fall within 100 steps (tests/hcgl_torchrl/experiments/test_segway.py).

The fall punishment is read from the state (a data edge STATE -> R_L): -10000 where the state
reached by the transition is outside the environment's box (``|alpha| > alpha_max``, a fall, or
``|s| > s_max``, out of the field), the same test that ends the episode with -10000 in
:class:`envs.SegwayEnv`.  The out-of-field case is included because every reward is negative: an
episode cut short without a punishment would look better to C_L than a long balanced one.
The reward of a transition is R_L evaluated on the next state (the induced environment reads a
block's reward edge at its next decision, or at the terminal cycle on the last state of an episode).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn

from ..blocks import ControlBlock, FunctionBlock
from ..config.fields import coerce, setting
from ..graph import ACTION, REWARD, STATE, ControlGraph

__all__ = ["segway_errors", "segway_low_reward", "LowReward", "position", "GainPolicy", "SegwayFlatPolicy",
           "segway_graph", "segway_flat_graph", "hcgl_agent", "flat_agent", "ALGOS", "SegwayHigh", "SegwayLow",
           "SegwayLowReward"]

ALGOS = ("rwr", "reps")


def position(x: torch.Tensor) -> torch.Tensor:
    """C_H's feature: the linear position ``s`` of the state ``[s, alpha, d_alpha, d_beta]``."""
    return x[..., 0:1]


def segway_errors(state: torch.Tensor, setpoint: torch.Tensor) -> torch.Tensor:
    """phi: ``[alpha - alpha_ref, d_alpha, d_beta]`` from the state ``[s, alpha, d_alpha, d_beta]``
    and the angle set-point ``alpha_ref [..., 1]`` (the position is dropped)."""
    return torch.cat([state[..., 1:2] - setpoint[..., 0:1], state[..., 2:4]], dim=-1)


class LowReward:
    """R_L: ``-e' M e`` on phi's output ``e``, and ``fall_reward`` instead where the state is outside
    the box (``|alpha| > alpha_max`` or ``|s| > s_max``: the environment's fall/out test)."""

    def __init__(self, M=(3.0, 0.1, 0.1), fall_reward: float = -10000.0, alpha_max: float = math.pi / 2,
                 s_max: float = 2.0):
        self.M = tuple(float(m) for m in M)
        if len(self.M) != 3:
            raise ValueError(f"segway low reward: M must have 3 diagonal weights (for phi's 3 outputs), got {M!r}")
        self.fall_reward, self.alpha_max, self.s_max = float(fall_reward), float(alpha_max), float(s_max)

    def __call__(self, e: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        M = torch.tensor(self.M, dtype=e.dtype, device=e.device)
        cost = -(e * e * M).sum(-1, keepdim=True)
        fall = (state[..., 1:2].abs() > self.alpha_max) | (state[..., 0:1].abs() > self.s_max)
        return torch.where(fall, torch.full_like(cost, self.fall_reward), cost)


def segway_low_reward(e: torch.Tensor, state: torch.Tensor, M=(3.0, 0.1, 0.1), fall_reward: float = -10000.0,
                      alpha_max: float = math.pi / 2, s_max: float = 2.0) -> torch.Tensor:
    """Functional form of :class:`LowReward` (``[..., 1]``)."""
    return LowReward(M, fall_reward, alpha_max, s_max)(e, state)


class GainPolicy(nn.Module):
    """The thesis's proportional controller over a vector: ``u = sum_i |k_i| x_i`` (one output).

    :class:`~hcgl_torchrl.policies.ProportionalPolicy` is element-wise (``u_i = |k_i| x_i``); the
    Segway's low level sums the three terms into one torque.  Deterministic, explored at parameter
    level by :class:`~hcgl_torchrl.policies.BlackBoxPolicy` (``act_with(x, theta)``)."""

    def __init__(self, in_dim: int):
        super().__init__()
        self.in_dim, self.out_dim, self.n_params = int(in_dim), 1, int(in_dim)

    def act_with(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        k = theta.to(torch.float64).abs()
        return (k * x.to(torch.float64)).sum(-1, keepdim=True).to(x.dtype)


class SegwayFlatPolicy(nn.Module):
    """The flat baseline's policy: C_H, phi and C_L of Fig. 4.5 composed into one deterministic
    policy of the joint parameters ``theta = [k_H, k_1, k_2, k_3]``::

        u = |k_1| (alpha - |k_H| s) + |k_2| d_alpha + |k_3| d_beta

    (the same functions as the graph's blocks, so the two agents act identically for equal gains)."""

    def __init__(self):
        super().__init__()
        self.in_dim, self.out_dim, self.n_params = 4, 1, 4
        self._high = GainPolicy(1)
        self._low = GainPolicy(3)

    def act_with(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        setpoint = self._high.act_with(position(x), theta[..., 0:1])
        return self._low.act_with(segway_errors(x, setpoint), theta[..., 1:4])


def segway_graph(high_policy, low_policy, high_learner=None, low_learner=None, *, gamma: float = 0.99,
                 low_reward=None) -> ControlGraph:
    """Fig. 4.5 as a :class:`ControlGraph` (not yet compiled).

    ``high_policy``: ``state [.., 4] -> alpha_ref [.., 1]``; ``low_policy``: ``phi [.., 3] -> u [.., 1]``;
    ``low_reward``: R_L's function ``(phi, state) -> [.., 1]`` (default :class:`LowReward`)."""
    g = ControlGraph()
    g.add("C_H", ControlBlock(high_policy, learner=high_learner, gamma=gamma))
    g.add("phi", FunctionBlock(segway_errors, out_dim=3, split_inputs=True))
    g.add("C_L", ControlBlock(low_policy, learner=low_learner, gamma=gamma))
    g.add("R_L", FunctionBlock(low_reward or LowReward(), out_dim=1, split_inputs=True))

    g.data(STATE, "C_H")
    g.data(STATE, "phi").data("C_H", "phi").data("phi", "C_L").data("C_L", ACTION)
    g.reward(REWARD, "C_H")
    g.data("phi", "R_L").data(STATE, "R_L").reward("R_L", "C_L")
    return g


@dataclass
class SegwayHigh:
    """C_H of the Segway HCGL agent (thesis §4.3.2, ``agent.high.*``; the pair group sets ``learner``
    and ``beta`` / ``eps``): ``alpha_ref = |k_H| s``, ``k_H ~ N(mu, sigma^2)`` drawn once per episode."""
    learner: str = setting("rwr", choices=ALGOS, help="RWR (temperature beta) or REPS (KL bound eps)")
    mu: Any = setting(0.0, type=float | list[float], help="initial mean of the gain (a number: every component)")
    sigma: Any = setting(0.02, type=float | list[float], ge=0, help="initial std of the gain (0: no exploration)")
    fit_every: int = setting(50, ge=1, help="update after this many of C_H's episodes (= env episodes) *(orig)*")
    beta: float = setting(1e-2, gt=0, help="RWR: temperature of the exponential reward transformation")
    eps: float = setting(5e-2, gt=0, help="REPS: KL bound of each update")


@dataclass
class SegwayLow(SegwayHigh):
    """C_L of the Segway HCGL agent (thesis §4.3.2, ``agent.low.*``): ``u = |k|' phi``, ``k ~ N(mu,
    sigma^2 I_3)`` drawn once per episode."""
    sigma: Any = setting(2.0, type=float | list[float], ge=0, help="initial std of the gains (0: no exploration)")
    fit_every: int = setting(25, ge=1, help="update after this many episodes")
    beta: float = setting(2e-3, gt=0, help="RWR: temperature of the exponential reward transformation")


@dataclass
class SegwayLowReward:
    """R_L (``agent.low_reward.*``): ``-e'diag(M)e`` on phi's output, ``fall_reward`` instead where
    ``|alpha| > alpha_max`` or ``|s| > s_max`` (the environment's fall/out test on the state reached)."""
    M: list[float] = setting([3.0, 0.1, 0.1], length=3, ge=0, help="diagonal weights on phi's 3 outputs")
    fall_reward: float = setting(-10000.0, help="reward of a fall or of leaving the field")
    alpha_max: float = setting(math.pi / 2, gt=0, help="fall angle (rad)")
    s_max: float = setting(2.0, gt=0, help="half-width of the field (m)")


def _learner(name: str, dist, settings: dict, gamma: float, who: str):
    from ..learners import REPS, RWR

    if name not in ALGOS:
        raise ValueError(f"segway {who}: learner must be one of {ALGOS}, got {name!r}")
    n = settings["fit_every"]
    if name == "rwr":
        return RWR(dist, n_episodes=n, beta=settings["beta"], gamma=gamma)
    return REPS(dist, n_episodes=n, eps=settings["eps"], gamma=gamma)


def _black_box(policy, mu, sigma, runs, seed, unbiased):
    from ..policies import BlackBoxPolicy, DiagonalGaussianDistribution

    P = policy.n_params
    mu = [float(mu)] * P if not isinstance(mu, (list, tuple)) else [float(m) for m in mu]
    sigma = [float(sigma)] * P if not isinstance(sigma, (list, tuple)) else [float(s) for s in sigma]
    dist = DiagonalGaussianDistribution(mu, sigma, n_runs=runs, seed=seed, unbiased=bool(unbiased))
    return BlackBoxPolicy(policy, dist), dist


def hcgl_agent(runs: int = 1, seed: int = 0, *, high: SegwayHigh | dict | None = None,
               low: SegwayLow | dict | None = None, gamma: float = 0.99,
               low_reward: SegwayLowReward | dict | None = None, unbiased: bool = True) -> ControlGraph:
    """The HCGL agent of thesis §4.3.2 on Fig. 4.5 (the original code's settings).

    ``high``: :class:`SegwayHigh` (C_H: ``alpha_ref = |k_H| s``, thesis sigma_high = 0.02, fit every 50
    episodes), ``low``: :class:`SegwayLow` (C_L: ``u = |k|' phi``, sigma_low = 2, fit every 25), either
    as dicts of their fields; both start at the null vector, both discount their episodic returns
    with ``gamma``.  ``low_reward``: :class:`SegwayLowReward`, R_L's settings.
    ``unbiased``: the weighted fit's variance with ``Z = sum w - sum w^2 / sum w`` *(orig,
    MushroomRL)* instead of the maximum-likelihood ``Z = sum w`` (see docs/segway.md).
    The thesis's "high level frozen for the first 2 epochs" is a trainer option
    (``trainer.freeze: {C_H: 2}``), not part of the graph.
    """
    from ..policies import ProportionalPolicy

    h = asdict(coerce(SegwayHigh, high, "agent.high"))
    lo = asdict(coerce(SegwayLow, low, "agent.low"))
    rl = coerce(SegwayLowReward, low_reward, "agent.low_reward")
    high_policy, high_dist = _black_box(ProportionalPolicy(4, 1, n_runs=runs, features=position, n_features=1),
                                        h["mu"], h["sigma"], runs, seed, unbiased)
    low_policy, low_dist = _black_box(GainPolicy(3), lo["mu"], lo["sigma"], runs, seed + 7919, unbiased)
    return segway_graph(high_policy, low_policy,
                        _learner(h["learner"], high_dist, h, gamma, "high"),
                        _learner(lo["learner"], low_dist, lo, gamma, "low"),
                        gamma=gamma, low_reward=LowReward(**asdict(rl)))


def segway_flat_graph(policy, learner=None, *, gamma: float = 0.99) -> ControlGraph:
    """The flat baseline: ``state -> C -> action``, C rewarded by the environment reward."""
    g = ControlGraph()
    g.add("C", ControlBlock(policy, learner=learner, gamma=gamma))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    return g


def flat_agent(runs: int = 1, seed: int = 0, *, learner: str = "rwr", mu=0.0, sigma=2.0, fit_every: int = 25,
               beta: float = 2e-3, eps: float = 5e-2, gamma: float = 0.99, unbiased: bool = True) -> ControlGraph:
    """Flat black-box baseline of §4.3.2: :class:`SegwayFlatPolicy` (the HCGL policy as one
    non-differentiable policy of 4 parameters), ``theta ~ N(mu, sigma^2 I_4)`` per episode (thesis:
    sigma 2, from the null vector), RWR (``beta``) or REPS (``eps``) fit every ``fit_every`` episodes;
    ``unbiased`` as in :func:`hcgl_agent`."""
    policy, dist = _black_box(SegwayFlatPolicy(), mu, sigma, runs, seed, unbiased)
    algo = _learner(learner, dist, {"fit_every": fit_every, "beta": beta, "eps": eps}, gamma, "flat")
    return segway_flat_graph(policy, algo, gamma=gamma)
