"""Ready-made :class:`~.learner.LossLearner` s on stock TorchRL losses and ``torchrl.modules.MLP``
networks (ReLU).  Each returns the learner; ``ControlBlock(learner.policy, learner=learner)`` is
the block.  Networks are built under a forked global RNG (their initial values are replaced per
run by the learner anyway), so building a learner does not consume the global torch RNG.

* :func:`sac_learner` -- ``SACLoss`` (v2: two Q-networks, TanhNormal actor).  The entropy weight is
  fixed (``alpha``): SACLoss learns one scalar ``log_alpha`` that all runs would share, which the
  learner refuses; ``alpha="auto"`` (learned) is accepted for ``n_runs = 1`` only.
* :func:`td3_learner` -- ``TD3Loss`` (target policy smoothing noise from the owned update RNG).
* :func:`ddpg_learner` -- ``DDPGLoss``.
* :func:`dqn_loss_learner` -- ``DQNLoss`` on a ``QValueActor`` (``double=True``: Double DQN).
* :func:`ppo_learner` -- ``ClipPPOLoss`` with a TanhNormal actor and a state-value critic;
  advantages per run (``normalize_advantage_exclude_dims=(0,)``).

Keyword arguments not listed go to :class:`~.learner.LossLearner` (``lr``, ``batch_size``,
``initial_size``, ``gamma``, ``target_update``, ...).
"""
from __future__ import annotations

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded, Categorical
from torchrl.modules import MLP, ProbabilisticActor, QValueActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss, DDPGLoss, DQNLoss, SACLoss, TD3Loss

from .learner import LossLearner

__all__ = ["sac_learner", "td3_learner", "ddpg_learner", "dqn_loss_learner", "ppo_learner"]


class _Concat(nn.Module):
    def forward(self, observation, action):
        return torch.cat([observation, action], -1)


def _mlp(i, o, hidden):
    return MLP(in_features=i, out_features=o, num_cells=list(hidden), activation_class=nn.ReLU)


def _q_net(in_dim, k, hidden):
    """``Q(observation, action)`` -> ``state_action_value``."""
    return TensorDictSequential(
        TensorDictModule(_Concat(), in_keys=["observation", "action"], out_keys=["_obs_action"]),
        TensorDictModule(_mlp(in_dim + k, 1, hidden), in_keys=["_obs_action"], out_keys=["state_action_value"]))


def _bounds(low, high):
    low, high = torch.as_tensor(low, dtype=torch.float32).reshape(-1), torch.as_tensor(high, dtype=torch.float32).reshape(-1)
    if low.shape != high.shape or not bool((low < high).all()):
        raise ValueError(f"action bounds: need low < high of the same size, got {low.tolist()}, {high.tolist()}")
    return low, high


def _tanh_actor(in_dim, low, high, hidden):
    k = low.numel()
    net = nn.Sequential(_mlp(in_dim, 2 * k, hidden), NormalParamExtractor())
    return ProbabilisticActor(TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"]),
                              in_keys=["loc", "scale"], distribution_class=TanhNormal,
                              distribution_kwargs={"low": low, "high": high}, spec=Bounded(low, high, (k,)),
                              return_log_prob=False)


def _build(fn):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        return fn()


def sac_learner(in_dim: int, action_low, action_high, n_runs: int, hidden=(256, 256), seed: int = 0,
                alpha: float | str = 0.2, **kw) -> LossLearner:
    """SAC (Haarnoja et al. 2018, v2) for a block with state size ``in_dim`` and actions in
    ``[action_low, action_high]``; ``alpha``: fixed entropy weight (``"auto"``: learned, R = 1 only)."""
    low, high = _bounds(action_low, action_high)
    auto = alpha == "auto"
    if auto and n_runs > 1:
        raise ValueError(f"sac_learner: alpha='auto' learns one log_alpha that all {n_runs} runs would share; "
                         f"pass a fixed alpha (e.g. alpha=0.2) or n_runs=1")
    loss = _build(lambda: SACLoss(_tanh_actor(in_dim, low, high, hidden), _q_net(in_dim, low.numel(), hidden),
                                  num_qvalue_nets=2, fixed_alpha=not auto, alpha_init=1.0 if auto else float(alpha),
                                  target_entropy=-float(low.numel())))
    return LossLearner(loss, n_runs, seed=seed, in_dim=in_dim, **kw)


def _det_actor(in_dim, low, high, hidden):
    """``a = low + (high - low) (tanh(net(x)) + 1) / 2``."""
    class _Scale(nn.Module):
        def forward(self, z):
            return low + (high - low) * (torch.tanh(z) + 1) / 2
    return TensorDictModule(nn.Sequential(_mlp(in_dim, low.numel(), hidden), _Scale()),
                            in_keys=["observation"], out_keys=["action"])


def td3_learner(in_dim: int, action_low, action_high, n_runs: int, hidden=(256, 256), seed: int = 0,
                sigma: float = 0.1, policy_noise: float = 0.2, noise_clip: float = 0.5, **kw) -> LossLearner:
    """TD3 (Fujimoto et al. 2018); exploration: Gaussian ``sigma * (high - low) / 2``."""
    low, high = _bounds(action_low, action_high)
    loss = _build(lambda: TD3Loss(_det_actor(in_dim, low, high, hidden), _q_net(in_dim, low.numel(), hidden),
                                  action_spec=Bounded(low, high, (low.numel(),)), num_qvalue_nets=2,
                                  policy_noise=policy_noise, noise_clip=noise_clip))
    pk = {"sigma": sigma, "low": low, "high": high, **kw.pop("policy_kwargs", {})}
    return LossLearner(loss, n_runs, seed=seed, in_dim=in_dim, policy_kwargs=pk, **kw)


def ddpg_learner(in_dim: int, action_low, action_high, n_runs: int, hidden=(256, 256), seed: int = 0,
                 sigma: float = 0.1, **kw) -> LossLearner:
    """DDPG (Lillicrap et al. 2016); exploration: Gaussian ``sigma * (high - low) / 2``."""
    low, high = _bounds(action_low, action_high)
    loss = _build(lambda: DDPGLoss(_det_actor(in_dim, low, high, hidden), _q_net(in_dim, low.numel(), hidden),
                                   delay_actor=True, delay_value=True))
    pk = {"sigma": sigma, "low": low, "high": high, **kw.pop("policy_kwargs", {})}
    return LossLearner(loss, n_runs, seed=seed, in_dim=in_dim, policy_kwargs=pk, **kw)


def dqn_loss_learner(in_dim: int, n_actions: int, n_runs: int, hidden=(256, 256), seed: int = 0,
                     double: bool = False, exploration=None, **kw) -> LossLearner:
    """DQN / Double DQN through ``DQNLoss``; the block outputs the action index as a float ``[R, E, 1]``;
    ``exploration``: a module of :mod:`hcgl_torchrl.value.exploration` (default greedy)."""
    actor = _build(lambda: QValueActor(_mlp(in_dim, n_actions, hidden), in_keys=["observation"],
                                       spec=Categorical(n_actions), action_space="categorical"))
    loss = DQNLoss(actor, action_space="categorical", delay_value=True, double_dqn=double)
    kw.setdefault("target_update", ("hard", 200))
    pk = {"exploration": exploration, **kw.pop("policy_kwargs", {})}
    return LossLearner(loss, n_runs, seed=seed, in_dim=in_dim, n_actions=n_actions, policy_kwargs=pk, **kw)


def ppo_learner(in_dim: int, action_low, action_high, n_runs: int, hidden=(64, 64), seed: int = 0,
                clip_epsilon: float = 0.2, entropy_coeff: float = 0.0, **kw) -> LossLearner:
    """PPO with the clipped objective (Schulman et al. 2017), GAE advantages, per-run normalisation."""
    low, high = _bounds(action_low, action_high)
    critic = lambda: ValueOperator(_mlp(in_dim, 1, hidden), in_keys=["observation"])  # noqa: E731
    loss = _build(lambda: ClipPPOLoss(_tanh_actor(in_dim, low, high, hidden), critic(), clip_epsilon=clip_epsilon,
                                      entropy_coeff=entropy_coeff, normalize_advantage=True,
                                      normalize_advantage_exclude_dims=(0,)))
    kw.setdefault("target_update", None)
    kw.setdefault("batch_size", 64)
    return LossLearner(loss, n_runs, seed=seed, in_dim=in_dim, **kw)
