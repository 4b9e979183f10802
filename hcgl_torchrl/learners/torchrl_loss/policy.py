"""The acting side of a :class:`~hcgl_torchrl.learners.torchrl_loss.LossLearner`: a control block's
policy built from the TorchRL loss's own actor (the same module, so every update is seen at the
next decision).  Block state ``[R, E, d]`` -> action ``[R, E, k]``.

* **Stochastic actors** (``ProbabilisticActor``: SAC, PPO, A2C): in training the action is sampled
  from the actor's distribution under ``ExplorationType.RANDOM``; with ``record_log_prob`` the
  policy also returns ``log_prob`` ``[R, E, 1]`` of the action it took (``records()`` /
  ``act_recorded``: the block stores it for on-policy losses).
* **Deterministic actors** (TD3, DDPG): training adds Gaussian noise ``sigma * (high - low) / 2``
  and clips to ``[low, high]``.
* **Q-value actors** (DQN): the loss's ``QValueActor`` gives ``action_value``; an exploration module
  of :mod:`hcgl_torchrl.value.exploration` picks the index (float ``[R, E, 1]``, as
  :class:`~hcgl_torchrl.value.QPolicy`).

Evaluation: when the policy is not in training mode (``ControlBlock`` in eval, i.e. the block is not
learning) or the caller set ``ExplorationType.DETERMINISTIC`` / ``MODE``, the actor runs under
``set_exploration_type(DETERMINISTIC)``: the distribution's deterministic value (TanhNormal: the
tanh of its mean), no noise, the greedy action -- as TorchRL's exploration modules do.

Randomness: every draw happens inside :class:`OwnedRNG` (``torch.random.fork_rng`` with a state
the policy owns and checkpoints), so acting never consumes the global torch RNG and a pickled
policy continues exactly.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type

__all__ = ["OwnedRNG", "LossPolicy"]


class OwnedRNG:
    """A private stream for code that draws from the global torch RNG (TorchRL distributions and
    losses do): ``with rng: ...`` runs the block on this stream and restores the global state."""

    def __init__(self, seed: int, device="cpu"):
        self.seed, self.device = int(seed), torch.device(device)
        self.state = torch.Generator(device=self.device).manual_seed(self.seed).get_state()
        self._fork = None

    def _move_to_device(self, device: torch.device) -> None:
        """:func:`~hcgl_torchrl.runtime.device.move_to_device`: the stream of ``device``'s global RNG
        (the one TorchRL draws from there), seeded with the seed; unchanged on the same device type."""
        if torch.device(device).type != self.device.type:
            self.__init__(self.seed, device)

    def __enter__(self):
        cuda = self.device.type == "cuda"
        self._fork = torch.random.fork_rng(devices=[self.device] if cuda else [], device_type=self.device.type)
        self._fork.__enter__()
        torch.cuda.set_rng_state(self.state, self.device) if cuda else torch.set_rng_state(self.state)
        return self

    def __exit__(self, *exc):
        self.state = torch.cuda.get_rng_state(self.device) if self.device.type == "cuda" else torch.get_rng_state()
        fork, self._fork = self._fork, None
        return fork.__exit__(*exc)

    def __getstate__(self):
        return {"seed": self.seed, "device": self.device, "state": self.state.clone(), "_fork": None}

    def __setstate__(self, state):
        """A saved stream (a copy, a checkpoint loaded onto any device): a stream of another device
        type continues as one seeded from it (:func:`~hcgl_torchrl.runtime.device.seed_from_state`)."""
        from ...runtime.device import seed_from_state

        self.__dict__.update(state)
        self.device = torch.device(self.__dict__.get("device") or "cpu")
        st = self.state.cpu()
        if st.numel() != torch.Generator(device=self.device).get_state().numel():
            st = torch.Generator(device=self.device).manual_seed(seed_from_state(st)).get_state()
        self.state = st


def deterministic_now(module: nn.Module) -> bool:
    return not module.training or exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE)


class LossPolicy(nn.Module):
    """See the module docstring.

    Args:
        actor: the loss's actor (``ProbabilisticActor``, deterministic actor or ``QValueActor``).
        kind: ``"stochastic"``, ``"deterministic"`` or ``"q"``.
        in_dim / out_dim: block state and action sizes (read by :class:`ControlBlock`).
        observation_key / action_key: the actor's input and output keys.
        seed: seed of the owned RNG.
        sigma, low, high: Gaussian exploration of deterministic actors (``low``/``high``: bounds).
        exploration: ``"q"`` actors: a module with ``select(action_value)`` (default greedy).
        record_log_prob: stochastic actors: also record the log-probability of the action taken.
    """

    def __init__(self, actor: nn.Module, kind: str, in_dim: int, out_dim: int, *, observation_key="observation",
                 action_key="action", seed: int = 0, sigma: float = 0.1, low=None, high=None, exploration=None,
                 record_log_prob: bool = False):
        super().__init__()
        if kind not in ("stochastic", "deterministic", "q"):
            raise ValueError(f"LossPolicy: kind must be 'stochastic', 'deterministic' or 'q', got {kind!r}")
        self.actor, self.kind = actor, kind
        self.in_dim, self.out_dim = int(in_dim), int(out_dim)
        self.observation_key, self.action_key = observation_key, action_key
        self.rng = OwnedRNG(seed)
        self.sigma = float(sigma)
        self.low = None if low is None else torch.as_tensor(low, dtype=torch.float32)
        self.high = None if high is None else torch.as_tensor(high, dtype=torch.float32)
        self.exploration = exploration
        self.record_log_prob = bool(record_log_prob) and kind == "stochastic"

    def records(self) -> dict:
        return {"log_prob": (1,)} if self.record_log_prob else {}

    def _td(self, x):
        return TensorDict({self.observation_key: x}, batch_size=x.shape[:-1])

    @torch.no_grad()
    def act_recorded(self, x: torch.Tensor):
        """``(action [R, E, k], {"log_prob": [R, E, 1]})`` (log-prob only for stochastic actors)."""
        det = deterministic_now(self)
        with set_exploration_type(ExplorationType.DETERMINISTIC if det else ExplorationType.RANDOM), self.rng:
            if self.kind == "q":
                q = self.actor(self._td(x)).get("action_value")
                a = (q.argmax(-1) if det or self.exploration is None else self.exploration.select(q))
                return a.unsqueeze(-1).to(x.dtype), {}
            td = self._td(x)
            if self.kind == "stochastic":
                dist = self.actor.get_dist(td)
                a = dist.deterministic_sample if det else dist.sample()
                rec = {"log_prob": dist.log_prob(a).unsqueeze(-1).to(x.dtype)} if self.record_log_prob else {}
                return a.to(x.dtype), rec
            a = self.actor(td).get(self.action_key)
            if not det and self.sigma > 0:
                half = 1.0 if self.low is None else (self.high - self.low) / 2
                a = a + self.sigma * half * torch.randn(a.shape, dtype=a.dtype, device=a.device)
            if self.low is not None:
                a = torch.maximum(torch.minimum(a, self.high.to(a.dtype)), self.low.to(a.dtype))
            return a.to(x.dtype), {}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act_recorded(x)[0]
