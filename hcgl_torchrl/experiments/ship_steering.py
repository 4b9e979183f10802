"""The ship-steering control graph of thesis Fig. 4.1 (§4.3.1).

C_H picks a position set-point; phi turns it into (heading error, distance) w.r.t. the ship; C_L
turns the heading error into the rudder command u; C_L's induced episode ends after 100 steps or
within 0.2 m of the set-point (big field: 2 m *(orig)*), and its alarm makes C_H pick a new set-point.
C_H is rewarded by R_gamma, the gamma = 0.99 discounted sum of environment rewards since its
decision (``high_reward="episode_discounted"``: the original code's accumulator, whose discount runs
on from the episode start, so that C_H's undiscounted return is the environment's J); C_L by
R_L = cos(heading error).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from ..blocks import ControlBlock, FunctionBlock, RewardAccumulator
from ..config.fields import coerce, setting
from ..graph import ACTION, REWARD, STATE, ControlGraph

__all__ = ["ship_errors", "ship_steering_graph", "FixedSetPoint", "FixedProportional", "fixed_agent", "ShipHigh",
           "ShipLow", "hcgl_agent"]

HIGH_REWARDS = ("discounted", "episode_discounted")


@dataclass
class ShipHigh:
    """C_H of the HCGL agent (thesis §4.3.1, small field): GPOMDP on a constant-mean diagonal Gaussian
    over set-points (``agent.high.*``)."""
    mu: list[float] = setting([75.0, 75.0], length=2, help="initial mean of the set-point (m)")
    sigma: list[float] = setting([40.0, 40.0], length=2, gt=0, help="initial std of the set-point (m)")
    eps: float = setting(10.0, gt=0, help="adaptive (norm-bounded) step of §3.9.1")
    fit_every: int = setting(20, ge=1, help="update after this many of C_H's induced episodes (= env episodes)")
    reward: str = setting("discounted", choices=HIGH_REWARDS,
                          help="R_gamma: 'discounted' restarts the discount at each decision; 'episode_discounted' "
                               "is the original code's (the discount runs on from the episode start)")


@dataclass
class ShipLow:
    """C_L of the HCGL agent (thesis §4.3.1): PGPE on ``u = |k| * heading error``, ``k ~ N(mu,
    sigma^2)`` per induced episode (``agent.low.*``)."""
    mu: float = setting(0.0, help="initial mean of the gain k")
    sigma: float = setting(1e-3, gt=0, help="initial std of the gain k")
    eps: float = setting(5e-4, gt=0, help="adaptive (norm-bounded) step of §3.9.1")
    fit_every: int = setting(10, ge=1, help="update after this many C_L induced episodes")
    horizon: int = setting(100, ge=1, help="C_L's induced episode: at most this many steps ...")
    close: float = setting(0.2, ge=0, help="... or until within this distance (m) of the set-point (big field: 2)")


def ship_errors(state: torch.Tensor, setpoint: torch.Tensor) -> torch.Tensor:
    """phi: ``[heading error, distance]`` of the ship ``[x, y, theta, omega]`` w.r.t. a set-point.

    The ship moves by ``(v sin theta, v cos theta)`` (Appendix A.3), so the heading towards the
    set-point is ``atan2(dx, dy)``; the error is wrapped to [-pi, pi).
    """
    dx = setpoint[..., 0:1] - state[..., 0:1]
    dy = setpoint[..., 1:2] - state[..., 1:2]
    err = torch.remainder(torch.atan2(dx, dy) - state[..., 2:3] + math.pi, 2 * math.pi) - math.pi
    return torch.cat([err, torch.sqrt(dx * dx + dy * dy)], dim=-1)


def _cos_heading_error(e: torch.Tensor) -> torch.Tensor:
    return torch.cos(e[..., 0:1])


def ship_steering_graph(high_policy, low_policy, high_learner=None, low_learner=None, *,
                        gamma: float = 0.99, low_horizon: int = 100, close: float = 0.2,
                        high_reward: str = "discounted") -> ControlGraph:
    """Fig. 4.1 as a :class:`ControlGraph` (not yet compiled)."""
    g = ControlGraph()
    g.add("C_H", ControlBlock(high_policy, learner=high_learner, gamma=1.0))
    g.add("phi", FunctionBlock(ship_errors, out_dim=2, split_inputs=True))
    g.add("C_L", ControlBlock(low_policy, learner=low_learner, horizon=low_horizon,
                              absorbing=lambda e: e[..., 1:2] < close))
    g.add("R_L", FunctionBlock(_cos_heading_error, out_dim=1))
    g.add("R_gamma", RewardAccumulator(high_reward, gamma))

    g.data(STATE, "phi").data("C_H", "phi").data("phi", "C_L").data("C_L", ACTION)
    g.data(STATE, "C_H")
    g.data("phi", "R_L").reward("R_L", "C_L")
    g.data(REWARD, "R_gamma").alarm("C_L", "R_gamma").reward("R_gamma", "C_H")
    g.alarm("C_L", "C_H")
    return g


class FixedSetPoint(torch.nn.Module):
    """C_H with fixed parameters: a set-point drawn from N(mu, sigma^2) at each decision (own generator)."""

    def __init__(self, mu=(75.0, 75.0), sigma=(40.0, 40.0), seed: int = 0):
        super().__init__()
        self.register_buffer("mu", torch.as_tensor(mu, dtype=torch.float64))
        self.register_buffer("sigma", torch.as_tensor(sigma, dtype=torch.float64))
        self.gen = torch.Generator().manual_seed(int(seed))
        self.out_dim = 2

    def forward(self, x):
        eps = torch.randn(x.shape[:-1] + (2,), generator=self.gen, dtype=x.dtype, device=x.device)
        return self.mu.to(x.dtype) + self.sigma.to(x.dtype) * eps


class FixedProportional(torch.nn.Module):
    """C_L with fixed parameters: ``u = |k| * heading error``, clipped to the rudder range."""

    def __init__(self, k: float = 1.0):
        super().__init__()
        self.k = abs(float(k))
        self.out_dim = 1

    def forward(self, e):
        return (self.k * e[..., 0:1]).clamp(-math.pi / 12, math.pi / 12)


def fixed_agent(runs: int = 1, seed: int = 0, mu: list[float] = (75.0, 75.0), sigma: list[float] = (40.0, 40.0),
                k: float = 1.0) -> ControlGraph:
    """Fig. 4.1 with fixed policies and no learners (benchmarks, smoke runs): C_H draws set-points
    from N(mu, sigma^2), C_L is ``u = |k| * heading error``."""
    return ship_steering_graph(FixedSetPoint(mu, sigma, seed=seed), FixedProportional(k))


def _heading_error(e: torch.Tensor) -> torch.Tensor:
    return e[..., 0:1]


def hcgl_agent(runs: int = 1, seed: int = 0, *, high: ShipHigh | dict | None = None,
               low: ShipLow | dict | None = None, gamma: float = 0.99) -> ControlGraph:
    """The HCGL agent of thesis §4.3.1 on Fig. 4.1 (the original code's settings, small field).

    C_H (:class:`ShipHigh`): GPOMDP on a constant-mean diagonal Gaussian set-point policy (mean and
    std learned, from mu and sigma), its own gamma 1 (R_gamma already discounts).  C_L
    (:class:`ShipLow`): PGPE on ``u = |k| * heading error``; its episodic returns discounted with
    ``gamma``.  ``high`` / ``low`` may be dicts of their fields (unknown keys fail by name).
    """
    from ..learners import GPOMDP, PGPE, AdaptiveStep
    from ..policies import (BlackBoxPolicy, DiagonalGaussianDistribution, DiagonalGaussianPolicy, ProportionalPolicy,
                            constant_feature)

    h, lo = asdict(coerce(ShipHigh, high, "agent.high")), asdict(coerce(ShipLow, low, "agent.low"))
    # constant mean (a linear policy on the constant feature) and learned diagonal std, as the original
    high_policy = DiagonalGaussianPolicy(4, 2, std=h["sigma"], n_runs=runs, features=constant_feature, n_features=1,
                                         weights=torch.as_tensor(h["mu"], dtype=torch.float64).unsqueeze(0), seed=seed)
    high_learner = GPOMDP(high_policy, n_episodes=h["fit_every"], step=AdaptiveStep(h["eps"]), gamma=1.0)
    dist = DiagonalGaussianDistribution([lo["mu"]], [lo["sigma"]], n_runs=runs, seed=seed + 7919)
    low_policy = BlackBoxPolicy(ProportionalPolicy(2, 1, n_runs=runs, features=_heading_error, n_features=1), dist)
    low_learner = PGPE(dist, n_episodes=lo["fit_every"], step=AdaptiveStep(lo["eps"]), gamma=gamma)
    return ship_steering_graph(high_policy, low_policy, high_learner, low_learner, gamma=gamma,
                               low_horizon=lo["horizon"], close=lo["close"], high_reward=h["reward"])
