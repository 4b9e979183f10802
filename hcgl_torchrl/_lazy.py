"""Lazy package exports (PEP 562), shared by the ``__init__`` modules of ``hcgl_torchrl``,
``hcgl_torchrl.io`` and ``irl``: a public name is imported from its submodule on first use, so a tool
that needs one light submodule (``python -m irl.cli --help``, reading a ``transitions/`` folder) does
not pay for TorchRL's import."""
from __future__ import annotations

import importlib
import sys


def lazy_exports(package: str, exports: dict[str, str]):
    """``(__getattr__, __dir__)`` for the package named ``package``, whose public name ``n`` lives in
    its submodule ``exports[n]``; a name is imported once, then kept in the package's namespace."""

    def __getattr__(name: str):
        if name in exports:
            value = getattr(importlib.import_module(f".{exports[name]}", package), name)
            setattr(sys.modules[package], name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        module = sys.modules[package]
        return sorted(set(vars(module)) | set(getattr(module, "__all__", exports)))

    return __getattr__, __dir__
