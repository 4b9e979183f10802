"""The one home of every private TorchRL / ATen use, each with a stock fallback.

The value learners' fast paths reach past public APIs in a few places (the replay buffer's storage
bookkeeping, ``QValueModule``'s greedy helpers, two fused ATen kernels).  Such names can change in
any release without notice, so they live here only, and are used only where the installed versions
are the tested ones (:data:`TESTED`).  Elsewhere, or with ``HCGL_COMPAT=stock`` in the environment,
every helper takes its *stock* path: public TorchRL / torch calls that give the same values (tested:
``tests/hcgl_torchrl/test_compat.py``), maybe slower.

``HCGL_COMPAT``:

* ``auto`` (default): the fast private path when torch, torchrl and tensordict match :data:`TESTED`,
  else the stock path (with one ``UserWarning`` saying which version differs);
* ``stock``: the stock path whatever the versions; it also leaves the process's ``malloc`` settings
  alone (:func:`hcgl_torchrl.value.memory.keep_freed_memory` becomes a no-op).

:func:`stock_path` switches to the stock path inside a ``with`` block (the tests compare both paths
in one process).
"""
from __future__ import annotations

import os
import warnings
from contextlib import contextmanager
from importlib import metadata

import torch

__all__ = ["TESTED", "ENV_VAR", "MODES", "installed_versions", "select_fast", "fast", "mode", "stock_path",
           "add_relu_", "relu_grad_", "tanh_grad_", "greedy_categorical", "storage_write", "storage_take",
           "td_get", "td_set"]

TESTED = {"torch": "2.13", "torchrl": "0.14.1", "tensordict": "0.14.3"}   # a prefix of the release numbers
ENV_VAR = "HCGL_COMPAT"
MODES = ("auto", "stock")


def _release(v: str) -> tuple:
    """``"2.13.0+cpu"`` -> ``(2, 13, 0)`` (local and pre-release tags dropped)."""
    out = []
    for part in v.split("+")[0].split("."):
        digits = "".join(c for c in part if c.isdigit()) if part[:1].isdigit() else ""
        if not digits:
            break
        out.append(int(digits))
    return tuple(out)


def installed_versions() -> dict:
    """Installed versions of the packages in :data:`TESTED` (``None`` if one is not installed)."""
    out = {}
    for name in TESTED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def select_fast(requested: str, versions: dict) -> tuple[bool, list[str]]:
    """Whether the fast private path applies for mode ``requested`` and ``versions``, and the
    packages whose version differs from :data:`TESTED`."""
    if requested not in MODES:
        raise ValueError(f"{ENV_VAR}={requested!r} is not a mode; set it to one of {MODES} (or unset it)")
    differ = [f"{n} {versions.get(n)} (tested {t})" for n, t in TESTED.items()
              if versions.get(n) is None or _release(versions[n])[:len(_release(t))] != _release(t)]
    return requested == "auto" and not differ, differ


_MODE = os.environ.get(ENV_VAR, "auto").strip().lower() or "auto"
_FAST, _DIFFER = select_fast(_MODE, installed_versions())
if _MODE == "auto" and _DIFFER:
    warnings.warn(f"hcgl_torchrl: untested {', '.join(_DIFFER)}; using the stock-API paths (same results, maybe "
                  f"slower); set {ENV_VAR}=stock to silence this", stacklevel=2)

# the private names, looked up once; a missing one turns the fast path off
try:
    from torchrl.modules import QValueModule as _QValueModule
    _ADD_RELU_ = torch.ops.aten._add_relu_.Tensor                 # h <- max(h + b, 0), one pass
    _RELU_GRAD_ = torch.ops.aten.threshold_backward.grad_input    # g <- g * (y > 0), in place
    _TANH_GRAD_ = torch.ops.aten.tanh_backward.grad_input         # g <- g * (1 - y^2), in place
    _CATEGORICAL, _CHOSEN = _QValueModule._categorical, _QValueModule._categorical_action_value
    from tensordict import TensorDict as _TensorDict
    _TD_GET_STR, _TD_GET_TUPLE = _TensorDict._get_str, _TensorDict._get_tuple
    _TD_SET_STR, _TD_SET_TUPLE = _TensorDict._set_str, _TensorDict._set_tuple
except (AttributeError, RuntimeError, ImportError):  # pragma: no cover - only on an untested torch/torchrl
    _FAST = False


def fast() -> bool:
    """Whether the helpers take their fast private path now."""
    return _FAST


def mode() -> str:
    """The requested mode (``HCGL_COMPAT``): ``"auto"`` or ``"stock"``."""
    return _MODE


@contextmanager
def stock_path():
    """Use the stock path inside the block (restored on exit; not thread-safe)."""
    global _FAST
    was, _FAST = _FAST, False
    try:
        yield
    finally:
        _FAST = was


# ---------------------------------------------------------------------- value/networks.py
def add_relu_(h: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``h <- max(h + b, 0)`` in place (fast: one fused ATen kernel)."""
    if _FAST:
        return _ADD_RELU_(h, b)
    return h.add_(b).relu_()


def relu_grad_(g: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """``g <- g * (y > 0)`` in place: the ReLU backward given its output ``y``."""
    if _FAST:
        return _RELU_GRAD_(g, y, 0, grad_input=g)
    return g.masked_fill_(y <= 0, 0)


def tanh_grad_(g: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """``g <- g * (1 - y^2)`` in place: the tanh backward given its output ``y``."""
    if _FAST:
        return _TANH_GRAD_(g, y, grad_input=g)
    return g.mul_(1 - y * y)


# ---------------------------------------------------------------------- value/actor.py
_stock_qvalue = None


def greedy_categorical(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(action [*B], chosen_action_value [*B, 1])`` of ``QValueModule(action_space="categorical")``
    on action values ``q`` ``[*B, A]`` (fast: its two static helpers, without the module dispatch)."""
    if _FAST:
        a = _CATEGORICAL(q)
        return a, _CHOSEN(q, a)
    global _stock_qvalue
    from tensordict import TensorDict
    from torchrl.modules import QValueModule

    if _stock_qvalue is None:
        _stock_qvalue = QValueModule(action_space="categorical")
    td = _stock_qvalue(TensorDict({"action_value": q}, batch_size=q.shape[:-1]))
    return td.get("action"), td.get("chosen_action_value")


# ---------------------------------------------------------------------- value/replay.py
def storage_write(storage, slot: torch.Tensor, data) -> None:
    """Write ``data`` at rows ``slot`` of a ``TensorStorage`` and make every row up to
    ``max(slot)`` readable (the storage's length is the high-water mark of written rows).

    Fast: ``set(set_cursor=False)``, then the storage's private cursor and length.  Stock: the
    public ``set`` adds the number of rows written to the length, and the storage serves rows
    ``[0, len)`` only, so rows past the length (never written: after the first write, ``empty()``,
    or loading a buffer saved on the fast path) are first written with zeros, making the storage
    full (it then serves every row); then the public ``set``."""
    if _FAST:
        storage.set(slot, data, set_cursor=False)
        storage._set_last_cursor(slot)
        storage._len = max(storage._len, int(slot.max()) + 1)
        return
    n, rows = len(storage), storage.max_size
    if n < rows:                         # the first write also initialises the storage from ``data``
        storage.set(torch.arange(n, rows), data[:1].expand(rows - n).clone().zero_())
    storage.set(slot, data)


def storage_take(storage, index: torch.Tensor, shape: tuple):
    """Rows ``index`` of a ``TensorStorage`` as a TensorDict of batch ``shape``.

    Fast: one ``index_select`` per stored field of the storage's TensorDict (``[M, 1]`` fields as
    ``[M]``: index_select's 2-D path is much slower for them).  Stock: the public ``get`` (advanced
    indexing, several times slower for ``[M, 4]`` fields)."""
    if _FAST:
        def take(v):
            flat = v.view(v.shape[0]) if v.dim() > 1 and v[0].numel() == 1 else v
            return torch.index_select(flat, 0, index).view(*shape, *v.shape[1:])

        return storage._storage.apply(take, batch_size=list(shape))
    return storage.get(index).reshape(*shape)


# ---------------------------------------------------------------------- graph/env.py, blocks/ (the control cycle)
def td_get(td, key, default=None):
    """``td.get(key, default)`` of a plain ``TensorDict`` (``None`` when missing, as the public
    ``get`` of the pinned tensordict; fast: its private ``_get_str`` /
    ``_get_tuple``, without the public call's key unravelling and checks; ~10 us less per call on
    this CPU, which adds up over the few dozen reads of a control cycle).  Other tensordict types
    (lazy stacks, tensorclasses) always take the public ``get``."""
    if _FAST and type(td) is _TensorDict:
        if isinstance(key, str):
            return _TD_GET_STR(td, key, default)
        return _TD_GET_TUPLE(td, key, default)
    return td.get(key, default)


def td_set(td, key, value):
    """``td.set(key, value)`` (not in place) of a plain ``TensorDict``, for a tensor whose leading
    dimensions are already ``td``'s batch shape (fast: its private ``_set_str`` / ``_set_tuple``
    with ``validated=True``, which skips the shape/device validation of the public call; the
    callers write tensors computed from ``td``'s own entries).  Returns ``td``."""
    if _FAST and type(td) is _TensorDict:
        if isinstance(key, str):
            _TD_SET_STR(td, key, value, validated=True, inplace=False, non_blocking=False)
        else:
            _TD_SET_TUPLE(td, key, value, validated=True, inplace=False, non_blocking=False)
        return td
    return td.set(key, value)
