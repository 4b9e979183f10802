"""A deterministic parametrised policy explored at parameter level (thesis §2.1, §3.9).

:class:`BlackBoxPolicy` combines a policy with ``act_with(x, theta)`` (e.g.
:class:`~hcgl_torchrl.policies.LinearPolicy`, :class:`~hcgl_torchrl.policies.ProportionalPolicy`)
and a parameter distribution ``D_rho`` into the control block's *stateful* policy: each environment
carries ``theta [R, E, P]`` (the block stores it under ``("hcgl", block, "state", "policy", "theta")``
and the induced transitions return it as ``transitions["policy"]["theta"]``), drawn from ``D_rho``
where an induced episode begins (``begin_episode``) and held until the next one.  PGPE, RWR and REPS
read those parameters back with the episode returns.
"""
from __future__ import annotations

import torch
from torch import nn

from ..blocks.base import Carried

__all__ = ["BlackBoxPolicy"]


class BlackBoxPolicy(nn.Module):
    """``act(x, state) = policy.act_with(x, state["theta"])``, ``theta ~ D_rho`` per induced episode.

    Args:
        policy: deterministic policy with ``act_with(x [*B, d], theta [*B, P])`` and ``n_params``.
        distribution: parameter distribution over ``P = policy.n_params`` with ``n_runs`` runs.
        key: name of the carried entry (``"theta"``).
    """

    def __init__(self, policy, distribution, key: str = "theta"):
        super().__init__()
        if not hasattr(policy, "act_with"):
            raise TypeError(f"BlackBoxPolicy: policy must implement act_with(x, theta); got {type(policy).__name__}")
        if distribution.dim != policy.n_params:
            raise ValueError(f"BlackBoxPolicy: the distribution is over {distribution.dim} parameters but "
                             f"{type(policy).__name__} has {policy.n_params}")
        self.policy, self.distribution, self.key = policy, distribution, key
        self.in_dim = getattr(policy, "in_dim", None)
        self.out_dim = getattr(policy, "out_dim", None)
        self.n_runs = distribution.n_runs

    def carried(self) -> dict:
        return {self.key: Carried((self.distribution.dim,), self.distribution.dtype)}

    @torch.no_grad()
    def begin_episode(self, state: dict, mask: torch.Tensor) -> dict:
        """Draw fresh parameters where ``mask [*B, 1]`` is set (``*B = [R, E]``, runs first); keep the
        others.  A leading batch size of 1 with ``R > 1`` (the block's dry run) gets run 0's mean."""
        old = state[self.key]
        B = old.shape[:-1]
        R = self.distribution.n_runs
        if len(B) >= 1 and B[0] == R:
            new = self.distribution.sample(B[1:])
        elif len(B) >= 1 and B[0] == 1:
            new = self.distribution.mean()[:1].reshape(1, *([1] * (len(B) - 1)), -1).expand_as(old)
        else:
            raise ValueError(f"BlackBoxPolicy: carried {self.key!r} has batch shape {list(B)}; expected [R={R}, ...]")
        out = dict(state)
        out[self.key] = torch.where(mask.reshape(*B, 1).to(torch.bool), new.to(old.dtype), old)
        return out

    def act(self, x: torch.Tensor, state: dict) -> torch.Tensor:
        return self.policy.act_with(x, state[self.key])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The policy at the distribution mean (evaluation), ``x [R | 1, ..., d]``."""
        mu = self.distribution.mean()
        if x.shape[0] != mu.shape[0]:
            x = x.expand(mu.shape[0], *x.shape[1:])
        theta = mu.reshape(mu.shape[0], *([1] * (x.ndim - 2)), -1).expand(*x.shape[:-1], -1)
        return self.policy.act_with(x, theta)
