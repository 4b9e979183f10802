"""Batched rollouts and REINFORCE on the *difficult* ship-steering preset (thesis §5.6.3).

Used twice by the ship IRL experiment (:mod:`.ship`): to train the experts' mean policy on the true
reward, and to train an imitator on every recovered reward (the thesis's metric: "the matching of the
features expectation is calculated from an expert trained with REINFORCE, using the same policy family
of the experts on the recovered reward function").

* Policy family (thesis §5.6.3): ``u = theta' f(x)`` with ``f`` the 3x3x6x2 Gaussian RBFs of
  :func:`policy_features` over the state box ``[0, 150]^2 x [-pi, pi] x [-pi/12, pi/12]`` (the thesis
  width rule "25% of overlapping", :meth:`hcgl_torchrl.features.GaussianRBF.generate`); REINFORCE
  explores with ``u ~ N(theta' f(x), std^2)``.
* Reward features (thesis §5.6.3): 20x20 tiles over ``(x, y)`` (:func:`reward_features` ``"tiles"``) or
  the 20x20 RBF variant of Fig. 5.13 (``"rbf"``), evaluated on the state before the transition.
* :func:`rollout` runs ``B`` episodes in one synchronous wave on the environment's pure dynamics
  (``ShipSteeringEnv._dynamics``, the function its TorchRL ``_step`` calls; calling it directly skips
  the TensorDict bookkeeping of every step).  An episode that ends (gate, out of the field) is frozen;
  its later steps are masked out.  It streams the discounted return, the summed REINFORCE score and
  the discounted feature returns; with ``record=True`` it also keeps the trajectories.
* :func:`reinforce` is REINFORCE with the component-wise variance-minimising baseline (the estimator of
  :class:`hcgl_torchrl.learners.REINFORCE`, here :func:`irl.phase2.gradients.reinforce_matrix` with the
  return as the single "feature") and the norm-bounded adaptive step
  (:class:`hcgl_torchrl.learners.steps.AdaptiveStep`), batched over ``R`` independent runs, each with
  its own reward weights.

Departures: the episode is cut at ``horizon`` control steps (default 400 in conf/irl/ship.yaml; the
environment's is 5000): with ``gamma = 0.99`` the steps after 400 weigh ``0.99^400 = 1.8%`` of a return,
and the trained expert reaches the gate well within 400 steps (docs/irl_ship.md).
"""
from __future__ import annotations

import math

import torch

from envs.ship_steering import ShipSteeringEnv
from hcgl_torchrl.features import GaussianRBF, Tiles
from hcgl_torchrl.learners.steps import AdaptiveStep

from ..phase2.gradients import reinforce_matrix

__all__ = ["make_env", "policy_features", "reward_features", "TileIndex", "rollout", "reinforce", "expert_params"]


def make_env(horizon: int = 400, **overrides) -> ShipSteeringEnv:
    """The difficult preset (``n = 1`` integration step, ``r_out = -10000``), float64, batch ``[1]``
    (only its parameters and dynamics are used: :func:`rollout` batches itself)."""
    return ShipSteeringEnv([1], preset="difficult", horizon=int(horizon), **overrides)


def policy_features(env: ShipSteeringEnv, n=(3, 3, 6, 2)) -> GaussianRBF:
    """The experts' policy features: ``n`` Gaussian RBFs over the state box (thesis §5.6.3)."""
    return GaussianRBF.generate(list(n), env.state_low, env.state_high)


class TileIndex(torch.nn.Module):
    """One tiling as reward features: ``forward`` gives the one-hot ``[..., K]`` of
    :class:`~hcgl_torchrl.features.Tiles`, ``index`` the active tile ``[..., 1]`` (what :func:`rollout`
    uses: a scatter-add instead of a dense one-hot per step)."""

    def __init__(self, tiles: Tiles):
        super().__init__()
        if tiles.n_tilings != 1:
            raise ValueError(f"TileIndex: one tiling expected, got {tiles.n_tilings}")
        self.tiles, self.n_features, self.in_dim = tiles, tiles.n_features, tiles.in_dim
        self._idx = Tiles(tiles.low, tiles.high, list(tiles.n_tiles), dims=tiles.dims, in_dim=tiles.in_dim,
                          output="index")

    def forward(self, x):
        return self.tiles(x)

    def index(self, x):
        return self._idx(x)


def reward_features(env: ShipSteeringEnv, kind: str = "tiles", n=(20, 20)):
    """Reward features over ``(x, y)``: ``"tiles"`` (one 20x20 tiling of the field) or ``"rbf"`` (20x20
    Gaussian RBFs, thesis width rule), a ``[..., 4] -> [..., 400]`` module reading columns 0 and 1."""
    lo, hi = env.params.field_low, env.params.field_high
    if kind == "tiles":
        return TileIndex(Tiles([lo, lo], [hi, hi], list(n), dims=[0, 1], in_dim=4))
    if kind == "rbf":
        return GaussianRBF.generate(list(n), [lo, lo], [hi, hi], dims=[0, 1], in_dim=4)
    raise ValueError(f"reward features must be 'tiles' or 'rbf', got {kind!r}")


@torch.no_grad()
def rollout(env: ShipSteeringEnv, theta: torch.Tensor, pfeat, horizon: int, gamma: float, std: float = 0.0,
            generator: torch.Generator | None = None, rfeat=None, omega: torch.Tensor | None = None,
            record: bool = False) -> dict:
    """``B`` episodes from the fixed start with ``u = theta_b' f(x) (+ std * noise)``.

    Args:
        theta: ``[B, P]`` policy parameters, one row per episode.
        pfeat: policy features ``f`` (``[..., 4] -> [..., P]``).
        std: exploration std (0: deterministic experts); the noise comes from ``generator``.
        rfeat: reward features ``phi`` (``[..., 4] -> [..., K]``); needed for ``Phi`` and for ``omega``.
        omega: ``[B, K]`` reward weights: the return uses ``r = phi(x)' omega`` instead of the
            environment's reward (the imitator of a recovered reward); termination is the environment's.
        record: keep ``observation``, ``action`` (as applied, clipped), ``next_observation``, ``mask``
            ``[B, T, .]`` and ``terminated [B]`` (the last step ended the episode before the horizon).

    Returns a dict with ``J [B]`` (discounted return), ``S [B, P]`` (summed score, when ``std > 0``),
    ``Phi [B, K]`` (discounted feature returns, when ``rfeat``), ``length [B]``, ``gate [B]`` (crossed the
    gate) and the recorded tensors.
    """
    if theta.ndim != 2:
        raise ValueError(f"rollout: theta must be [B, P], got {list(theta.shape)}")
    if std > 0 and generator is None:
        raise ValueError("rollout: a stochastic rollout (std > 0) needs a seeded torch.Generator")
    if omega is not None and rfeat is None:
        raise ValueError("rollout: omega (recovered reward weights) needs the reward features rfeat")
    B, dt = theta.shape[0], torch.float64
    u_max = env.params.u_max
    x = env._initial_state(torch.Size([B]))
    alive = torch.ones(B, dtype=torch.bool)
    J = torch.zeros(B, dtype=dt)
    S = torch.zeros_like(theta) if std > 0 else None
    Phi = None if rfeat is None else torch.zeros(B, rfeat.n_features, dtype=dt)
    one_tiling = isinstance(rfeat, TileIndex)
    length = torch.zeros(B, dtype=torch.long)
    gate = torch.zeros(B, dtype=torch.bool)
    rec = ([], [], [], [])
    disc = 1.0
    # the whole episode's noise at once, row b first: episode b's draws do not depend on how long the
    # other episodes of the batch last, nor on how many follow it (runs appended later keep the earlier ones')
    noise = torch.randn(B, int(horizon), generator=generator, dtype=dt) if std > 0 else None
    for t in range(int(horizon)):
        f = pfeat(x)
        mean = (f * theta).sum(-1)
        u = mean if std <= 0 else mean + std * noise[:, t]
        nxt, r, term = env._dynamics(x, u.unsqueeze(-1))
        r, term = r[:, 0], term[:, 0]
        a = alive.to(dt)
        if rfeat is not None and one_tiling:        # one active tile: index arithmetic, no one-hot
            k = rfeat.index(x)                                                   # [B, 1]
            Phi.scatter_add_(1, k, (disc * a).unsqueeze(-1))
            if omega is not None:
                r = omega.gather(1, k)[:, 0]
        elif rfeat is not None:
            phi = rfeat(x).to(dt)
            Phi.add_(phi * (disc * a).unsqueeze(-1))
            if omega is not None:
                r = (phi * omega).sum(-1)
        J.add_(disc * a * r)
        if S is not None:
            S.add_(f * ((u - mean) * a / std ** 2).unsqueeze(-1))
        length.add_(alive.long())
        if record:
            for lst, v in zip(rec, (x, u.clamp(-u_max, u_max).unsqueeze(-1), nxt, alive)):
                lst.append(v)
        gate |= alive & term & ~_out(env, nxt)
        alive = alive & ~term
        x = torch.where(alive.unsqueeze(-1), nxt, x)
        disc *= gamma
        if not bool(alive.any()):
            break
    out = {"J": J, "S": S, "Phi": Phi, "length": length, "gate": gate}
    if record:
        obs, act, nx, m = (torch.stack(v, 1) for v in rec)
        out.update(observation=obs, action=act, next_observation=nx, mask=m, terminated=~alive)
    return out


def _out(env, x):
    lo, hi = env._lo, env._hi
    return (x[..., 0] < lo) | (x[..., 1] < lo) | (x[..., 0] > hi) | (x[..., 1] > hi)


def reinforce(env, pfeat, theta0: torch.Tensor, iterations: int, n_episodes: int, std: float, eps: float,
              gamma: float, horizon: int, generator: torch.Generator, rfeat=None, omega=None, log=None) -> dict:
    """REINFORCE (thesis §2.1, component-wise optimal baseline) on ``R`` independent runs at once.

    ``theta0 [R, P]`` is each run's start; every iteration draws ``n_episodes`` episodes per run with
    exploration ``std`` and takes the adaptive step ``sqrt(eps / g'g) g``.  ``omega [R, K]`` replaces the
    environment's reward of run ``r`` by ``phi(x)' omega_r``.  Returns ``theta [R, P]`` and the mean
    stochastic return per iteration ``curve [iterations, R]``."""
    R, P = theta0.shape
    theta = theta0.clone().to(torch.float64)
    step = AdaptiveStep(eps)
    om = None if omega is None else omega.repeat_interleave(n_episodes, 0)
    curve = []
    for it in range(int(iterations)):
        out = rollout(env, theta.repeat_interleave(n_episodes, 0), pfeat, horizon, gamma, std, generator,
                      rfeat, om)
        J = out["J"].view(R, n_episodes, 1)
        g = reinforce_matrix(out["S"].view(R, n_episodes, P), J)[..., 0]           # [R, P]
        if not bool(torch.isfinite(g).all()):
            raise FloatingPointError(f"REINFORCE on the ship: non-finite gradient at iteration {it}")
        delta, _ = step(g)
        theta = theta + delta
        curve.append(J.mean((1, 2)))
        if log is not None and (it % max(1, iterations // 10) == 0 or it == iterations - 1):
            log(f"  REINFORCE it {it:4d}: mean J {float(J.mean()):10.2f}, mean length "
                f"{float(out['length'].double().mean()):6.1f}")
    return {"theta": theta, "curve": torch.stack(curve) if curve else torch.zeros(0, R, dtype=torch.float64)}


def expert_params(mean: torch.Tensor, var: float, shape, generator: torch.Generator) -> torch.Tensor:
    """``theta_i ~ N(mean, var I)``, ``[*shape, P]`` (thesis §5.6.3: variance 0.1)."""
    return mean + math.sqrt(var) * torch.randn(*shape, mean.shape[-1], generator=generator, dtype=torch.float64)
