"""The experts and imitators of the ship IRL experiment (thesis §5.6.3), on the *difficult* preset,
trained and rolled out by the library's learners (:class:`hcgl_torchrl.learners.REINFORCE`,
:class:`hcgl_torchrl.learners.EpisodeRunner`).

Used twice by :mod:`.ship`: to train the experts' mean policy on the true reward, and to train an
imitator on every recovered reward (the thesis's metric: "the matching of the features expectation is
calculated from an expert trained with REINFORCE, using the same policy family of the experts on the
recovered reward function").

* Policy family (thesis §5.6.3): ``u = theta' f(x)`` with ``f`` the 3x3x6x2 Gaussian RBFs of
  :func:`policy_features` over the state box ``[0, 150]^2 x [-pi, pi] x [-pi/12, pi/12]`` (the thesis
  width rule "25% of overlapping", :meth:`hcgl_torchrl.features.GaussianRBF.generate`); REINFORCE
  explores with ``u ~ N(theta' f(x), std^2)`` (:class:`hcgl_torchrl.policies.GaussianPolicy`).
* Reward features (thesis §5.6.3): 20x20 tiles over ``(x, y)`` (:func:`reward_features` ``"tiles"``) or
  the 20x20 RBF variant of Fig. 5.13 (``"rbf"``), evaluated on the state before the transition.
* :func:`train_reinforce`: REINFORCE with the component-wise variance-minimising baseline and the
  norm-bounded adaptive step (:class:`hcgl_torchrl.learners.AdaptiveStep`), batched over ``R``
  independent runs on an ``[R, n_episodes]`` environment, each run with its own reward weights
  (:class:`hcgl_torchrl.learners.LinearReward`, ``r = phi(x)' omega_r``) or the environment's reward.
* :func:`evaluate`: deterministic rollouts ``u = theta_b' f(x)``, one per parameter row, recorded as
  :class:`irl.data.Demonstrations` with their discounted return, gate flag and feature returns.

Departures: the episode is cut at ``horizon`` control steps (default 400 in conf/irl/ship.yaml; the
environment's is 5000): with ``gamma = 0.99`` the steps after 400 weigh ``0.99^400 = 1.8%`` of a return,
and the trained expert reaches the gate well within 400 steps (docs/irl_ship.md).
"""
from __future__ import annotations

import math

import torch

from envs.ship_steering import ShipSteeringEnv
from hcgl_torchrl.features import GaussianRBF, Tiles
from hcgl_torchrl.learners import REINFORCE, AdaptiveStep, EpisodeRunner, LinearReward
from hcgl_torchrl.policies import GaussianPolicy, LinearPolicy

from ..data import Demonstrations
from ..features import StateFeatures, feature_returns

__all__ = ["make_env", "policy_features", "reward_features", "linear_reward", "train_reinforce", "evaluate",
           "expert_params"]


def make_env(batch_size=(1, 1), horizon: int = 400, **overrides) -> ShipSteeringEnv:
    """The difficult preset (``n = 1`` integration step, ``r_out = -10000``), float64, batch ``[R, E]``,
    episodes cut at ``horizon`` control steps (then truncated)."""
    return ShipSteeringEnv(list(batch_size), preset="difficult", horizon=int(horizon), seed=0, **overrides)


def policy_features(env: ShipSteeringEnv, n=(3, 3, 6, 2)) -> GaussianRBF:
    """The experts' policy features: ``n`` Gaussian RBFs over the state box (thesis §5.6.3)."""
    return GaussianRBF.generate(list(n), env.state_low, env.state_high)


def reward_features(env: ShipSteeringEnv, kind: str = "tiles", n=(20, 20)):
    """Reward features over ``(x, y)``: ``"tiles"`` (one 20x20 tiling of the field, one-hot) or ``"rbf"``
    (20x20 Gaussian RBFs, thesis width rule), a ``[..., 4] -> [..., 400]`` module reading columns 0, 1."""
    lo, hi = env.params.field_low, env.params.field_high
    if kind == "tiles":
        return Tiles([lo, lo], [hi, hi], list(n), dims=[0, 1], in_dim=4)
    if kind == "rbf":
        return GaussianRBF.generate(list(n), [lo, lo], [hi, hi], dims=[0, 1], in_dim=4)
    raise ValueError(f"reward features must be 'tiles' or 'rbf', got {kind!r}")


def linear_reward(rfeat, omega: torch.Tensor) -> LinearReward:
    """``r = phi(x)' omega_r`` per run (``omega [R, K]``); one-hot tiles are read through their index
    view (the same tiles with ``output="index"``: a gather per step instead of a dense product)."""
    if isinstance(rfeat, Tiles) and rfeat.output == "one_hot":
        rfeat = Tiles(rfeat.low, rfeat.high, list(rfeat.n_tiles), offsets=rfeat.offsets, dims=rfeat.dims,
                      in_dim=rfeat.in_dim, output="index")
    return LinearReward(rfeat, omega)


def train_reinforce(pfeat, theta0: torch.Tensor, iterations: int, n_episodes: int, std: float, eps: float,
                    gamma: float, horizon: int, seed: int, reward: LinearReward | None = None, log=None) -> dict:
    """REINFORCE (thesis §2.1, component-wise optimal baseline) on ``R`` independent runs at once.

    ``theta0 [R, P]`` is each run's start; every iteration is one wave of ``n_episodes`` episodes per run
    (:class:`~hcgl_torchrl.learners.EpisodeRunner` on an ``[R, n_episodes]`` environment, exploration
    ``std``) and one :class:`~hcgl_torchrl.learners.REINFORCE` update with the adaptive step
    ``sqrt(eps / g'g) g``.  ``reward`` replaces the environment's reward (run ``r``: its own weights).
    ``seed`` seeds the runner, which reseeds the policy's generator every wave (runs stay independent).
    Returns ``theta [R, P]`` and the mean stochastic return per iteration ``curve [iterations, R]``."""
    R, P = theta0.shape
    env = make_env((R, n_episodes), horizon)
    policy = GaussianPolicy(4, 1, std=float(std), n_runs=R, features=pfeat, n_features=P,
                            weights=theta0.to(torch.float64).unsqueeze(-1), seed=int(seed))
    runner = EpisodeRunner(env, policy, block="ship", gamma=gamma, reward=reward, seed=int(seed))
    learner = REINFORCE(policy, int(n_episodes), AdaptiveStep(float(eps)), gamma=float(gamma))
    curve = []
    for it in range(int(iterations)):
        stats = learner.observe(runner.run())
        curve.append(stats["J"])
        if log is not None and (it % max(1, iterations // 10) == 0 or it == iterations - 1):
            log(f"  REINFORCE it {it:4d}: mean J {float(stats['J'].mean()):10.2f}, mean length "
                f"{float(stats['length'].mean()):6.1f}")
    theta = policy.get_params()
    return {"theta": theta, "curve": torch.stack(curve) if curve else torch.zeros(0, R, dtype=torch.float64)}


def evaluate(theta: torch.Tensor, pfeat, horizon: int, gamma: float, rfeat=None) -> dict:
    """Deterministic rollouts ``u = theta_b' f(x)`` from the fixed start, one per row of ``theta [B, P]``
    (each row its own run of an ``[B, 1]`` environment).

    Returns ``demos`` (:class:`~irl.data.Demonstrations` ``[B, T]``: the applied, clipped actions,
    ``params = theta``), ``J [B]`` (discounted return of the environment's reward), ``length [B]``,
    ``terminated [B]`` (ended at the gate or out of the field before the horizon), ``gate [B]`` (crossed
    the gate) and, with ``rfeat``, ``Phi [B, K]`` (discounted feature returns,
    :func:`irl.features.feature_returns`)."""
    if theta.ndim != 2:
        raise ValueError(f"evaluate: theta must be [B, P], got {list(theta.shape)}")
    B, P = theta.shape
    env = make_env((B, 1), horizon)
    policy = LinearPolicy(4, 1, n_runs=B, features=pfeat, n_features=P, weights=theta.to(torch.float64).unsqueeze(-1))
    td = EpisodeRunner(env, policy, block="ship", gamma=gamma).rollout()[:, 0]          # [B, T]
    m = td["mask"]
    T = m.shape[-1]
    u_max = env.params.u_max
    demos = Demonstrations(td["observation"], td["action"].clamp(-u_max, u_max), td["next", "observation"], m,
                           params=theta, source="ship experts")
    length = m.sum(-1)
    last = (length - 1).clamp(min=0)
    rows = torch.arange(B)
    term = td["next", "terminated"][rows, last, 0]
    x_end = td["next", "observation"][rows, last]
    lo, hi = env.params.field_low - env.boundary_tol, env.params.field_high + env.boundary_tol
    out = (x_end[:, :2] < lo).any(-1) | (x_end[:, :2] > hi).any(-1)
    disc = gamma ** torch.arange(T, dtype=torch.float64)
    res = {"demos": demos, "J": (td["next", "reward"][..., 0] * disc * m).sum(-1), "length": length,
           "terminated": term, "gate": term & ~out}
    if rfeat is not None:
        res["Phi"] = feature_returns(demos, StateFeatures(rfeat), gamma)
    return res


def expert_params(mean: torch.Tensor, var: float, shape, generator: torch.Generator) -> torch.Tensor:
    """``theta_i ~ N(mean, var I)``, ``[*shape, P]`` (thesis §5.6.3: variance 0.1)."""
    return mean + math.sqrt(var) * torch.randn(*shape, mean.shape[-1], generator=generator, dtype=torch.float64)
