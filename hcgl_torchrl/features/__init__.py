"""Batched feature modules (thesis §3.11): ``[..., d] -> [..., n_features]`` ``nn.Module`` s, usable as
the ``fn`` of a :class:`~hcgl_torchrl.blocks.FunctionBlock`.

Each has ``in_dim`` (input size, for the graph to check), ``n_features`` (= ``size``), an optional
``dims`` selection of input columns, and a ``generate`` factory laying out the thesis's uniform sets
from ``low`` / ``high`` / counts (as MushroomRL's ``Tiles.generate`` / ``GaussianRBF.generate``).
"""
from .fourier import FourierBasis
from .polynomial import PolynomialBasis, monomial_exponents
from .rbf import GaussianRBF, thesis_rbf_scale
from .tiles import Tiles

__all__ = ["Tiles", "GaussianRBF", "thesis_rbf_scale", "FourierBasis", "PolynomialBasis", "monomial_exponents"]
