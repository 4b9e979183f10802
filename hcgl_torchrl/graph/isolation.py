"""What keeps one compiled graph from reaching into another, and names the block that failed.

* :func:`wired_copies`: :meth:`ControlGraph.compile` wires per-compile copies of the blocks it is
  given, never the blocks themselves.  Wiring sets a block's name, input / alarm / reward keys,
  ``in_keys`` / ``out_keys`` and, when undeclared, the ``out_dim`` inferred by a dry run; on the
  user's object that would tie it to the last graph compiled (a second graph, or a second compile
  with another env, would rewire the first one's blocks).  A copy is shallow, as adding an
  ``nn.Module`` to two containers is in PyTorch: the policy, the learner, a ``FunctionBlock``'s
  ``fn`` and every parameter stay the objects the user holds, shared by every graph the block sits
  in; only the block's own attributes (and its containers) are new.
* :func:`block_error`: an exception raised inside a block during a control cycle, re-raised as a
  ``RuntimeError`` that names the block (``block 'phi' (FunctionBlock ship_errors) raised
  ValueError: ...``), chained from the original.
"""
from __future__ import annotations

import copy

__all__ = ["wired_copies", "block_label", "block_error"]


def _wired_copy(block):
    new = copy.copy(block)           # a new __dict__ holding the same values
    for k, v in new.__dict__.items():
        if isinstance(v, (dict, list, set)):
            new.__dict__[k] = copy.copy(v)   # _modules, _parameters, hooks, key lists: new containers, same items
    return new


def wired_copies(blocks: dict) -> dict:
    """``{name: shallow copy}`` of the builder's blocks, for one compile."""
    return {n: _wired_copy(b) for n, b in blocks.items()}


def block_label(module) -> str:
    """``'phi' (FunctionBlock ship_errors)``: the block's name, its type and what it runs (a
    ``FunctionBlock``'s ``fn`` or a ``ControlBlock``'s policy)."""
    name = getattr(module, "head_name", None) or getattr(module, "name", None)
    kind = type(module).__name__
    inner = getattr(module, "fn", None)
    if inner is None:
        inner = getattr(module, "policy", None)
    if inner is not None:
        kind += " " + (getattr(inner, "__name__", None) or type(inner).__name__)
    return f"{name!r} ({kind})"


def block_error(module, err: Exception, where: str = "") -> RuntimeError:
    """The ``RuntimeError`` to raise ``from err`` for an exception inside ``module`` (``where``: e.g.
    ``" in the terminal cycle"``)."""
    return RuntimeError(f"block {block_label(module)} raised {type(err).__name__}{where}: {err}")
