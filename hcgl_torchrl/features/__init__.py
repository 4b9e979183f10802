"""Batched feature modules (thesis §3.11): ``[..., d] -> [..., n_features]`` ``nn.Module`` s, usable as
the ``fn`` of a :class:`~hcgl_torchrl.blocks.FunctionBlock`.

Each has ``in_dim`` (input size, for the graph to check), ``n_features`` (= ``size``), an optional
``dims`` selection of input columns, and a ``generate`` factory laying out the thesis's uniform sets
from counts and a box (as MushroomRL's ``Tiles.generate`` / ``GaussianRBF.generate``).  Every factory
takes its arguments in one order: the sizes first, then ``low, high`` (sequences, one entry per
dimension), then keyword-only ``dims``, ``in_dim`` and options:

* ``Tiles.generate(n_tilings, n_tiles, low, high, *, uniform=True, dims=None, in_dim=None, output="one_hot")``
* ``GaussianRBF.generate(n_centers_per_dim, low, high, *, dims=None, in_dim=None, constant=False, margin=0.1)``
* ``FourierBasis.generate(max_frequency, low, high, *, dims=None, in_dim=None)``
* ``PolynomialBasis.generate(max_degree, low=None, high=None, *, dims=None, in_dim=None)``
* ``thesis_rbf_scale(n_centers, *, low, high)``

A size or a scalar where ``low``/``high`` go (an argument in another position) is an error that
shows the call.
"""
from .fourier import FourierBasis
from .polynomial import PolynomialBasis, monomial_exponents
from .rbf import GaussianRBF, thesis_rbf_scale
from .tiles import Tiles

__all__ = ["Tiles", "GaussianRBF", "thesis_rbf_scale", "FourierBasis", "PolynomialBasis", "monomial_exponents"]
