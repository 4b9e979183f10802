"""A reward block built from a recovered (or any linear) reward: ``r = phi(s, a)' omega``.

Gradient IRL (thesis Ch. 5, §3.12) recovers a reward linear in features, ``R_omega = phi' omega``
with ``omega`` on the simplex; the thesis names feeding such a reward back to a hierarchical agent as
future work (its conclusions).  :class:`LinearRewardBlock` is that reward as an ordinary function block (§4.1.3):
its data edges give the state vector ``s`` (and, with ``action_dim``, an action ``a`` as its last
entries), it outputs ``phi(s, a)' omega`` of size 1, and it plugs into any control block's reward
edge (``g.reward("R", "C_L")``) in place of a hand-written reward function.

Timing: a control block reads its reward edge at its *next* decision (docs/blocks.md,
"ControlBlock"), so the block's value on the next decision state is the reward of a transition: a
reward recovered with features of the next state (``irl.StateFeatures(..., on="next")``) is the
one that matches.  The features are

* a state-feature module ``f(x) -> [..., K]`` with an integer ``n_features``
  (:mod:`hcgl_torchrl.features`: RBFs, polynomials, tiles, ...): ``r = f(s)' omega``;
* an IRL reward-feature module ``phi(x, u, x')`` (:mod:`irl.features`): an
  :class:`irl.StateFeatures` is evaluated through its state features on ``s`` (its ``on`` says which
  state of a recorded transition the data's reward read; in the graph the block sees the state on
  its edges); any other one is called as ``phi(s, a, s)``.

``omega`` is ``[K]`` (every run) or ``[R, K]`` (one reward per run, batched over the ``[R, E]``
leading dims).  :meth:`LinearRewardBlock.from_reward_json` reads the ``reward.json`` that
``python -m irl.cli`` (and ``+exp=irl_to_hcgl``) write, with the features as a module or the YAML
file of the IRL run (``conf/irl/features/*.yaml``).
"""
from __future__ import annotations

import inspect
import json
from pathlib import Path

import torch
from torch import nn

from .. import keys as K
from .._compat import td_get, td_set
from .base import Carried
from .function import FunctionBlock

__all__ = ["LinearReward", "LinearRewardBlock", "load_features"]


def _n_features(features, where: str) -> int:
    n = getattr(features, "n_features", None)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"{where}: the features {type(features).__name__} have no positive integer n_features "
                         f"(got {n!r}); pass a feature module of hcgl_torchrl.features or irl.features")
    return n


def _wraps_state_features(features) -> bool:
    """An :class:`irl.StateFeatures` (or alike): a reward-feature module that evaluates its state-feature
    module ``features`` on the state or the next state (``on``)."""
    return isinstance(getattr(features, "features", None), nn.Module) and getattr(features, "on", None) in ("state",
                                                                                                           "next")


def _takes_transition(features) -> bool:
    """Whether ``features`` is a reward-feature module ``phi(x, u, x')`` (three tensor arguments)."""
    try:
        params = [p for p in inspect.signature(features.forward if isinstance(features, nn.Module)
                                               else features).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    except (TypeError, ValueError):
        return False
    return len(params) >= 3


class LinearReward(nn.Module):
    """``r = phi(s, a)' omega`` on a state vector ``[..., d_s + action_dim]`` -> ``[..., 1]``.

    ``omega [K]`` is shared by every run; ``omega [R, K]`` gives run ``r`` (the first leading dim of
    the input) its own weights.  See the module docstring for the accepted ``features``."""

    def __init__(self, features: nn.Module, omega, action_dim: int = 0):
        super().__init__()
        where = "LinearRewardBlock"
        if isinstance(action_dim, bool) or not isinstance(action_dim, int) or action_dim < 0:
            raise ValueError(f"{where}: action_dim must be an int >= 0 (the trailing entries of the input that are "
                             f"the action), got {action_dim!r}")
        if _wraps_state_features(features):
            features = features.features          # irl.StateFeatures: its state features on s
            self.transition = False
        else:
            self.transition = _takes_transition(features)
        K = _n_features(features, where)
        w = torch.as_tensor(omega, dtype=torch.float64).detach().clone()
        if w.ndim not in (1, 2) or w.shape[-1] != K:
            raise ValueError(f"{where}: omega has shape {list(w.shape)}, but the features "
                             f"{type(features).__name__} give {K}; pass omega [{K}] (one reward) or [R, {K}] "
                             f"(one per run), or the features it was recovered with")
        if not bool(torch.isfinite(w).all()):
            raise ValueError(f"{where}: omega is NaN or infinite at {(~torch.isfinite(w)).nonzero().tolist()[:4]}; "
                             f"recover the reward again or replace the failed entries")
        self.features, self.action_dim, self.n_features = features, action_dim, K
        self.register_buffer("omega", w)
        f_in = getattr(features, "in_dim", None)
        self.in_dim = f_in + action_dim if isinstance(f_in, int) else None
        self.out_dim = 1

    def phi(self, x: torch.Tensor) -> torch.Tensor:
        """The features ``[..., K]`` of the state vector ``x`` (state, then ``action_dim`` action entries)."""
        d = x.shape[-1] - self.action_dim
        s, a = x[..., :d], x[..., d:]
        return self.features(s, a, s) if self.transition else self.features(s)

    def run_weights(self, batch_size) -> torch.Tensor:
        """``omega`` per environment, ``[*batch_size, K]`` (``[R, K]`` weights on a ``[R, E]`` batch)."""
        w = self.omega if self.omega.ndim == 2 else self.omega.unsqueeze(0)
        R = batch_size[0] if len(batch_size) else 1
        if w.shape[0] not in (1, R):
            raise ValueError(f"LinearRewardBlock: omega holds {w.shape[0]} runs' weights, the batch has {R} runs "
                             f"(batch size {list(batch_size)}); pass omega [{R}, K] or one shared omega [K]")
        return w.reshape(w.shape[0], *([1] * (len(batch_size) - 1)), w.shape[-1]).expand(*batch_size, w.shape[-1])

    def forward(self, x: torch.Tensor, w: torch.Tensor | None = None) -> torch.Tensor:
        """``phi(x)' omega``; ``w [..., K]``: per-row weights instead (rows whose run is known only
        by what they carry, as in the graph's terminal cycle)."""
        f = self.phi(x).to(torch.float64)
        if w is not None:
            return (f * w.to(torch.float64)).sum(-1, keepdim=True).to(x.dtype)
        w = self.omega
        if w.ndim == 2:
            R = x.shape[0] if x.ndim >= 2 else 1
            if w.shape[0] not in (1, R):
                raise ValueError(f"LinearRewardBlock: omega holds {w.shape[0]} runs' weights, the batch has {R} runs "
                                 f"(first dim of {list(x.shape)}); pass omega [{R}, K] or one shared omega [K]")
            w = w.reshape(w.shape[0], *([1] * (f.ndim - 2)), w.shape[-1]) if f.ndim >= 2 else w[0]
        return (f * w).sum(-1, keepdim=True).to(x.dtype)

    def extra_repr(self) -> str:
        return f"n_features={self.n_features}, action_dim={self.action_dim}, omega={list(self.omega.shape)}"


def load_features(features, where: str = "features"):
    """A feature module as given, or built by Hydra from a YAML file with a ``_target_`` (the
    ``--features`` file of ``python -m irl.cli``, ``conf/irl/features/*.yaml``)."""
    if isinstance(features, nn.Module) or (callable(features) and not isinstance(features, (str, Path))):
        return features
    if not isinstance(features, (str, Path)):
        raise TypeError(f"{where}: expected a feature module or the path of its YAML config, got "
                        f"{type(features).__name__}")
    p = Path(features)
    if not p.is_file():
        raise FileNotFoundError(f"{where}: no file {p}; give the YAML file of the reward features (a _target_, "
                                f"see conf/irl/features/) or the feature module itself")
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    try:
        return instantiate(OmegaConf.load(p))
    except Exception as err:  # noqa: BLE001 - Hydra wraps every failure; keep its message
        raise ValueError(f"{where} {p}: could not build the feature module ({str(err).splitlines()[0]})") from None


class LinearRewardBlock(FunctionBlock):
    """A function block whose output is the linear reward ``phi(s, a)' omega`` of its inputs.

    Args:
        features: see the module docstring (a module, or use :meth:`from_reward_json` for a YAML file).
        omega: ``[K]`` or ``[R, K]`` weights.
        action_dim: the trailing entries of the state vector that are the action ``a`` (connect the
            acting block's output as the last data edge); 0: a reward of the state only.
    """

    kind = "reward"

    def __init__(self, features: nn.Module, omega, *, action_dim: int = 0):
        reward = LinearReward(load_features(features), omega, action_dim)
        super().__init__(reward, out_dim=1, in_dim=reward.in_dim)

    @property
    def omega(self) -> torch.Tensor:
        return self.fn.omega

    def carried(self):
        c = super().carried()
        if self.fn.omega.ndim == 2:   # per-run weights ride along, for the terminal cycle's flat rows
            c["omega"] = Carried((self.fn.n_features,), torch.float64)
        return c

    def forward(self, td):
        x = self._inputs(td)
        if self.fn.omega.ndim == 2:
            key = self.carried_key("omega")
            if self._terminal(td):          # done rows [n]: each carries its own run's weights
                out = self.fn(x, td_get(td, key))
            else:
                out = self.fn(x)
                td_set(td, K.nxt(key), self.fn.run_weights(td.batch_size))
        else:
            out = self.fn(x)
        if self.active_key is not None:
            out = self._set_carried(td, "out", out)
        td.set(K.out_key(self.name), out)
        return td

    @classmethod
    def from_reward_json(cls, path, features, *, action_dim: int = 0) -> "LinearRewardBlock":
        """The block of a recovered reward: ``path`` is a ``reward.json`` (``{"reward": {"omega": [...]}}``,
        as ``python -m irl.cli`` writes it; ``{"omega": [...]}`` works too, and ``[R, K]`` weights),
        ``features`` the module or YAML file it was recovered with."""
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"LinearRewardBlock.from_reward_json: no file {p}; give the reward.json that "
                                    f"python -m irl.cli --out <dir> wrote (<dir>/reward.json)")
        try:
            data = json.loads(p.read_text())
        except (OSError, ValueError) as err:
            raise ValueError(f"{p}: not a JSON file ({err}); write it again with python -m irl.cli") from None
        rew = data.get("reward", data) if isinstance(data, dict) else None
        omega = rew.get("omega") if isinstance(rew, dict) else None
        if omega is None:
            raise ValueError(f"{p}: no reward weights (expected the key reward.omega, as python -m irl.cli writes "
                             f"it; top-level keys: {sorted(data) if isinstance(data, dict) else type(data).__name__})")
        try:
            w = torch.as_tensor(omega, dtype=torch.float64)
        except (TypeError, ValueError, RuntimeError):
            raise ValueError(f"{p}: reward.omega is not a list of numbers (got {str(omega)[:60]}); write it again "
                             f"with python -m irl.cli") from None
        feats = load_features(features, f"LinearRewardBlock.from_reward_json({p.name})")
        inner = feats.features if _wraps_state_features(feats) else feats
        K = _n_features(inner, f"{p}")
        declared = data.get("n_features") if isinstance(data, dict) else None
        if w.ndim not in (1, 2) or w.shape[-1] != K or (isinstance(declared, int) and declared != K):
            src = features if isinstance(features, (str, Path)) else type(inner).__name__
            raise ValueError(f"{p}: reward.omega has {w.shape[-1] if w.ndim else 0} weights"
                             f"{f' (n_features {declared})' if isinstance(declared, int) else ''}, but the features "
                             f"{src} give {K}; pass the features file the reward was recovered with")
        return cls(feats, w, action_dim=action_dim)
