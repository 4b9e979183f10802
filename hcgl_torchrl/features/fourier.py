"""Fourier (cosine) basis (thesis §3.11.3), batched."""
from __future__ import annotations

import math

import torch

from ._common import FeatureModule, as_bounds, as_box, as_int, as_int_matrix, grid_points

__all__ = ["FourierBasis"]

_GENERATE = "FourierBasis.generate(max_frequency, low, high, *, dims=None, in_dim=None)"


class FourierBasis(FeatureModule):
    r"""Cosine Fourier basis :math:`\varphi_k(x) = \cos(\pi c_k^T x_{norm})` (thesis §3.11.3).

    :math:`x_{norm} = (x - x_{low}) / (x_{high} - x_{low})` maps the box to ``[0, 1]^d`` (inputs outside
    it are not clamped: the cosines simply continue).  Feature ``k`` has the integer frequency vector
    ``frequencies[k]``; ``c = 0`` is the constant feature 1.

    Args:
        low, high: the box normalised to ``[0, 1]``, one entry per selected dimension.
        frequencies: ``[n_features, d]`` non-negative integer frequency vectors.
        dims: input columns the features read; ``None``: the whole input.
        in_dim: size of the whole input; needed only with ``dims`` for the graph to check it.

    Use :meth:`generate` for the full set of the thesis.
    """

    def __init__(self, low, high, frequencies, dims=None, in_dim=None):
        owner = "FourierBasis"
        low, high = as_bounds(owner, low, high)
        d = low.numel()
        c = as_int_matrix(owner, "frequencies", frequencies, d)
        super().__init__(owner, d, dims, in_dim)
        self.n_features = int(c.shape[0])
        self.register_buffer("low", low)
        self.register_buffer("high", high)
        self.register_buffer("frequencies", c)
        self._rebuild()

    def _rebuild(self) -> None:
        self.register_buffer("_pi_c", math.pi * self.frequencies.to(self.low.dtype).T, persistent=False)  # [d, k]

    @classmethod
    def generate(cls, max_frequency, low, high, *, dims=None, in_dim=None) -> "FourierBasis":
        r"""All ``(n + 1)^d`` frequency vectors ``c in {0, ..., n}^d`` (``n = max_frequency``) over the
        box ``[low, high]`` (sequences, one entry per dimension), as §3.11.3 lists them: row-major, last
        dimension fastest (``[0,0], [0,1], [0,2], [1,0], ...`` for ``n = 2``, ``d = 2``).  MushroomRL
        ``FourierBasis.generate`` builds the same set with the first dimension fastest.  The low-level
        ship controller of §4.3 uses ``n = 10`` over 2 inputs (121 features).

        The order of every factory of :mod:`hcgl_torchrl.features`: sizes, then ``low, high``, then
        keyword-only ``dims``, ``in_dim`` and options.
        """
        owner = "FourierBasis.generate"
        n = as_int(owner, "max_frequency", max_frequency, minimum=0, signature=_GENERATE)
        low, high = as_box(owner, low, high, _GENERATE)
        axis = torch.arange(n + 1, dtype=torch.long)
        return cls(low, high, grid_points([axis] * low.numel()), dims=dims, in_dim=in_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self._prepare(x)
        s = (x - self.low.to(x.dtype)) / (self.high - self.low).to(x.dtype)
        return torch.cos(s @ self._pi_c.to(x.dtype))

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, max_frequency={int(self.frequencies.max())}"
