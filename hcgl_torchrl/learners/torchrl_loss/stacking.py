"""Per-run parameters for a TorchRL loss: every ``nn.Linear`` of its networks becomes a
:class:`RunLinear` holding ``R`` independent layers (runs are independent replicas: they never share parameters).

A TorchRL ``LossModule`` keeps each network ``<name>`` as a stateless-style module plus its
parameters in ``<name>_params`` (a ``TensorDictParams``, batch ``[Q]`` when the loss keeps an
ensemble, e.g. SAC's two Q-networks) and, when it has one, ``target_<name>_params``.
:func:`stack_loss_networks` rewrites all three in place:

* each ``nn.Linear(in, out)`` is replaced by ``RunLinear(R, in, out)`` (weights ``[R, out, in]``,
  biases ``[R, out]``), applied to ``[R, *B, in]`` inputs with one batched product, so run ``r``'s
  output depends only on run ``r``'s weights and inputs;
* each run (and each ensemble member) is initialised like ``nn.Linear`` (``U(-1/sqrt(in),
  1/sqrt(in))`` for weights and biases) from a generator seeded ``seed + r`` -- run ``r`` starts
  from the same weights whatever ``R`` is (the user's initial values are not kept);
* targets become detached copies of the new parameters, as TorchRL makes them.

Refused, with an error naming the layer: any other layer that owns parameters (convolutions,
normalisation, recurrent cells, lazy layers) and any parameter of the loss outside its networks
(SAC's learned ``log_alpha``: one scalar shared by every run) when ``R > 1``.  Buffers of the networks stay
shared (constants such as bounds).  Gradients are per run only if the loss reduces over the batch
with a mean (TorchRL's default ``reduction="mean"``): the learner multiplies the loss by ``R``.
"""
from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictParams
from torch import nn

__all__ = ["RunLinear", "StackingError", "stack_loss_networks", "loss_networks"]


class StackingError(ValueError):
    """A loss cannot be turned into ``R`` independent copies; the message names the layer."""


class RunLinear(nn.Module):
    """``R`` independent ``nn.Linear(in_features, out_features)``: ``y[r] = x[r] W[r]^T + b[r]``.

    Input ``[R, *B, in]`` (with ``R = 1`` any leading shape).  Works under ``torch.vmap`` (TorchRL
    losses vmap their Q-ensembles over the ensemble dimension of the parameters)."""

    def __init__(self, n_runs: int, in_features: int, out_features: int, bias: bool = True,
                 dtype: torch.dtype = torch.float32):
        super().__init__()
        self.n_runs, self.in_features, self.out_features = int(n_runs), int(in_features), int(out_features)
        self.weight = nn.Parameter(torch.zeros(self.n_runs, self.out_features, self.in_features, dtype=dtype))
        self.bias = nn.Parameter(torch.zeros(self.n_runs, self.out_features, dtype=dtype)) if bias else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        R = self.n_runs
        if x.ndim >= 2 and x.shape[0] == R:
            h = x.reshape(R, -1, x.shape[-1])
        elif R == 1:
            h = x.reshape(1, -1, x.shape[-1])
        else:
            raise ValueError(f"RunLinear: input of shape {list(x.shape)} has no leading run dimension of size {R}; "
                             f"feed [R, *B, {self.in_features}] data (R = {R})")
        y = torch.matmul(h, self.weight.transpose(-1, -2))
        if self.bias is not None:
            y = y + self.bias.unsqueeze(-2)
        return y.reshape(*x.shape[:-1], self.out_features)

    def extra_repr(self) -> str:
        return f"n_runs={self.n_runs}, in_features={self.in_features}, out_features={self.out_features}"


def loss_networks(loss: nn.Module) -> list[str]:
    """Names ``X`` of the functional networks of a TorchRL loss (``X_params`` and module ``X``)."""
    names = []
    for key, mod in loss._modules.items():
        if key.endswith("_params") and not key.startswith("target_") and isinstance(mod, TensorDictParams):
            name = key[: -len("_params")]
            if isinstance(loss.__dict__.get(name), nn.Module):
                names.append(name)
    return names


def _swap_linears(module: nn.Module, n_runs: int, where: str) -> list[str]:
    """Replace every ``nn.Linear`` below ``module`` by a :class:`RunLinear`; refuse other layers
    that own parameters.  Returns the dotted paths of the replaced layers."""
    paths = []
    for path, m in list(module.named_modules()):
        if isinstance(m, nn.Linear) and not isinstance(m, nn.modules.lazy.LazyModuleMixin):
            continue
        own = [n for n, _ in m.named_parameters(recurse=False)]
        if isinstance(m, nn.modules.lazy.LazyModuleMixin) or own:
            raise StackingError(
                f"LossLearner: cannot give each run its own copy of layer {where}.{path} ({type(m).__name__}, "
                f"parameters {own}): only nn.Linear layers (and layers without parameters) are stacked over runs; "
                f"build the network from nn.Linear / torchrl.modules.MLP layers (materialise lazy layers first)")
    for path, m in list(module.named_modules()):
        if isinstance(m, nn.Linear):
            parent_path, _, attr = path.rpartition(".")
            parent = module.get_submodule(parent_path) if parent_path else module
            new = RunLinear(n_runs, m.in_features, m.out_features, m.bias is not None, dtype=m.weight.dtype)
            setattr(parent, attr, new)
            paths.append(path)
    return paths


def _init_linear_(w: torch.Tensor, b: torch.Tensor | None, g: torch.Generator) -> None:
    """``nn.Linear``'s default: weights and bias ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))``."""
    bound = 1.0 / math.sqrt(w.shape[-1])
    w.copy_((torch.rand(w.shape, generator=g, dtype=w.dtype) * 2 - 1) * bound)
    if b is not None:
        b.copy_((torch.rand(b.shape, generator=g, dtype=b.dtype) * 2 - 1) * bound)


@torch.no_grad()
def stack_loss_networks(loss: nn.Module, n_runs: int, seed: int = 0) -> dict[str, list[str]]:
    """Make every network of ``loss`` per run (see the module docstring); returns ``{network:
    [stacked layer paths]}``.  Call once, before building optimisers and target updaters."""
    names = loss_networks(loss)
    if not names:
        raise StackingError(f"LossLearner: {type(loss).__name__} has no functional networks (no <name>_params "
                            f"entries); pass a torchrl.objectives.LossModule built from its networks")
    net_params = {id(p) for n in names for p in getattr(loss, n + "_params").values(True, True)}
    stray = [n for n, p in loss.named_parameters() if id(p) not in net_params]
    if stray and n_runs > 1:
        raise StackingError(
            f"LossLearner: {type(loss).__name__} has parameters outside its networks {stray}, which one loss "
            f"would share across all {n_runs} runs; fix them (SACLoss: fixed_alpha=True, alpha_init=...) or use "
            f"n_runs=1")
    gens = [torch.Generator().manual_seed(int(seed) + r) for r in range(n_runs)]
    done = {}
    for name in names:
        module, old = loss.__dict__[name], getattr(loss, name + "_params")
        done[name] = _swap_linears(module, n_runs, name)
        fresh = TensorDict.from_module(module, as_module=True)
        ens = tuple(old.batch_size)
        if ens:   # an ensemble: [Q, R, ...] parameters of its own, buffers repeated
            fresh = TensorDictParams(fresh.apply(
                lambda p: nn.Parameter(p.data.expand(*ens, *p.shape).clone()) if isinstance(p, nn.Parameter)
                else p.expand(*ens, *p.shape).clone(), batch_size=[*ens]), no_convert=True)
        for path in done[name]:
            keys = tuple(path.split("."))
            w, b = fresh.get((*keys, "weight")), fresh.get((*keys, "bias"), None)
            for q in range(math.prod(ens)):
                wq = w.data.reshape(-1, *w.shape[len(ens):])[q]
                bq = None if b is None else b.data.reshape(-1, *b.shape[len(ens):])[q]
                for r in range(n_runs):
                    _init_linear_(wq[r], None if bq is None else bq[r], gens[r])
        setattr(loss, name + "_params", fresh)
        if "target_" + name + "_params" in loss._modules:
            setattr(loss, "target_" + name + "_params",
                    TensorDictParams(fresh.apply(lambda p: nn.Buffer(p.data.clone())), no_convert=True))
    loss.to(next(loss.parameters()).device)     # drops the loss's cached views of the old parameters
    return done
