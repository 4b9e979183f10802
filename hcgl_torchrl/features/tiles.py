"""Tile coding (thesis §3.11.1), batched."""
from __future__ import annotations

import torch

from ._common import FeatureModule, as_bounds, as_box, as_int, as_int_vector, prod

__all__ = ["Tiles"]

_GENERATE = ("Tiles.generate(n_tilings, n_tiles, low, high, *, uniform=True, dims=None, in_dim=None, "
             "output='one_hot')")

_OUTPUTS = ("one_hot", "index")


class Tiles(FeatureModule):
    r"""Tile coding: several uniform tilings of a box, one active tile per tiling (thesis §3.11.1).

    Every tiling is a uniform grid of ``n_tiles[i]`` tiles of width ``w_i = (high_i - low_i) / n_tiles[i]``
    in each dimension ``i``, shifted by ``offsets[t, i] * w_i`` (offsets are in tile widths, so tiling
    ``t`` covers ``[low + offsets[t] * w, high + offsets[t] * w]``).  For a point ``x`` the active tile of
    tiling ``t`` has per-dimension index ``floor((x_i - low_i) / w_i - offsets[t, i])``, and flat index
    (row-major: the last dimension varies fastest, so ``weights.view(*n_tiles)`` is the grid)

    .. math:: j_t(x) = t \prod_i n_i + \sum_i k_{t,i} \prod_{l > i} n_l .

    Args:
        low, high: corners of the (unshifted) grid, one entry per selected dimension.
        n_tiles: tiles per dimension (an int is used for every dimension).
        offsets: per-tiling shift in tile widths, shape ``[n_tilings, d]``, or ``[n_tilings]`` for the same
            shift in every dimension; ``None``: a single unshifted tiling.
        dims: input columns the tiles read (e.g. ``[0, 1, 2]`` for ``(x, y, theta)`` of the 4-D ship
            state); ``None``: the whole input.
        in_dim: size of the whole input; needed only with ``dims`` for the graph to check it.
        output: ``"one_hot"``: ``[..., n_tilings * prod(n_tiles)]`` in the input's dtype, the
            concatenation of the tilings' one-hot vectors (``n_tilings`` ones per row); ``"index"``:
            ``[..., n_tilings]`` int64, the position of each tiling's one in that concatenation (the
            tile's index inside tiling ``t`` is that minus ``t * prod(n_tiles)``), for tabular or sparse
            linear learners (``theta[idx].sum(-1)`` is the linear value).

    Departures from the thesis's code (MushroomRL ``Tiles``): a point outside a tiling is clamped to
    the border tile of each dimension it leaves (MushroomRL returns no active tile there, and its
    tiles are half-open so ``x = high`` is outside); the flat index runs over the last dimension
    fastest (MushroomRL: the first).  NaN inputs are not supported.

    Use :meth:`generate` for the thesis's layout of several tilings that all cover ``[low, high]``.
    """

    def __init__(self, low, high, n_tiles, offsets=None, dims=None, in_dim=None, output: str = "one_hot"):
        owner = "Tiles"
        low, high = as_bounds(owner, low, high)
        d = low.numel()
        super().__init__(owner, d, dims, in_dim)
        n = as_int_vector(owner, "n_tiles", n_tiles, d, minimum=1)
        if output not in _OUTPUTS:
            raise ValueError(f"{owner}: output must be one of {_OUTPUTS}, got {output!r}")
        if offsets is None:
            offsets = torch.zeros(1, d, dtype=torch.float64)
        else:
            try:
                offsets = torch.as_tensor(offsets, dtype=torch.float64)
            except (TypeError, ValueError, RuntimeError):
                raise ValueError(f"{owner}: offsets must be a [n_tilings, d] or [n_tilings] array of numbers, "
                                 f"got {offsets!r}") from None
            if offsets.ndim == 0:
                offsets = offsets.reshape(1, 1)
            if offsets.ndim == 1:
                offsets = offsets.unsqueeze(-1)
            if offsets.ndim != 2 or offsets.shape[0] == 0 or offsets.shape[1] not in (1, d):
                raise ValueError(f"{owner}: offsets must have shape [n_tilings, {d}] or [n_tilings], "
                                 f"got {list(offsets.shape)}")
            if not torch.isfinite(offsets).all():
                raise ValueError(f"{owner}: offsets must be finite")
            offsets = offsets.expand(-1, d).clone()
        self.n_tiles = n
        self.n_tilings = int(offsets.shape[0])
        self.tiles_per_tiling = prod(n)
        self.output = output
        self.n_features = self.n_tilings * self.tiles_per_tiling
        self.register_buffer("low", low)
        self.register_buffer("high", high)
        self.register_buffer("offsets", offsets)
        self.register_buffer("_max_index", torch.tensor([k - 1 for k in n], dtype=torch.float64), persistent=False)
        self.register_buffer("_strides", torch.tensor([prod(n[i + 1:]) for i in range(d)], dtype=torch.long),
                             persistent=False)
        self.register_buffer("_bases", torch.arange(self.n_tilings, dtype=torch.long) * self.tiles_per_tiling,
                             persistent=False)
        self._rebuild()

    def _rebuild(self) -> None:
        width = (self.high - self.low) / torch.tensor(self.n_tiles, dtype=self.low.dtype, device=self.low.device)
        self.register_buffer("width", width, persistent=False)
        self.register_buffer("origins", self.low + self.offsets * width, persistent=False)  # tiling corners

    @classmethod
    def generate(cls, n_tilings, n_tiles, low, high, *, uniform: bool = True, dims=None, in_dim=None,
                 output: str = "one_hot") -> "Tiles":
        r"""``n_tilings`` tilings of ``n_tiles`` tiles (an int, or one per dimension), displaced so that
        every one covers ``[low, high]`` (sequences, one entry per dimension).

        The layout of the thesis's code (MushroomRL ``Tiles.generate``, Fig. 3.2): tiles are widened to
        ``w = (high - low) / (n_tiles - (T - 1) / T)`` (``T = n_tilings``) and tiling ``t`` starts at
        ``low - (T - 1 - v_t) / T * w`` with ``v_t = (t * s) mod T``: with ``uniform=True`` the shift
        ``s`` is 1 in every dimension (consecutive tilings displaced by ``w / T`` along the diagonal);
        with ``uniform=False`` ``s_i = 2 i + 1``, the first odd numbers (the displacement the thesis
        cites from [84]).  Tiling 0 ends exactly at ``high``, tiling ``T - 1`` starts exactly at ``low``.
        With one tiling this is the plain grid over ``[low, high]`` (the flat ship agent's 5x5x8 tiles,
        §4.3).  MushroomRL's default is ``uniform=False``; the thesis's figure is uniform.

        The order of every factory of :mod:`hcgl_torchrl.features`: sizes, then ``low, high``, then
        keyword-only ``dims``, ``in_dim`` and options.
        """
        owner = "Tiles.generate"
        T = as_int(owner, "n_tilings", n_tilings, minimum=1, signature=_GENERATE)
        low, high = as_box(owner, low, high, _GENERATE)
        d = low.numel()
        n = torch.tensor(as_int_vector(owner, "n_tiles", n_tiles, d, minimum=1, signature=_GENERATE),
                         dtype=torch.float64)
        if not isinstance(uniform, bool):
            raise ValueError(f"{owner}: uniform must be True or False, got {uniform!r}")
        lag = (T - 1) / T
        width = (high - low) / (n - lag)
        shift = torch.ones(d, dtype=torch.float64) if uniform else 2 * torch.arange(d, dtype=torch.float64) + 1
        v = torch.remainder(torch.arange(T, dtype=torch.float64).unsqueeze(-1) * shift, T)  # [T, d]
        start = low - lag * width
        return cls(start, start + n * width, n_tiles, offsets=v / T, dims=dims, in_dim=in_dim, output=output)

    def tile_indices(self, x: torch.Tensor) -> torch.Tensor:
        """Per-dimension tile index of every tiling, ``[..., n_tilings, d]`` int64 (clamped to the grid)."""
        return self._tile_indices(self._prepare(x))

    def _tile_indices(self, x: torch.Tensor) -> torch.Tensor:
        z = ((x.unsqueeze(-2) - self.origins.to(x.dtype)) / self.width.to(x.dtype)).floor_()
        return torch.minimum(z.clamp_min_(0), self._max_index.to(x.dtype)).long()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self._prepare(x)
        flat = (self._tile_indices(x) * self._strides).sum(-1) + self._bases  # [..., n_tilings]
        if self.output == "index":
            return flat
        out = torch.zeros(*flat.shape[:-1], self.n_features, dtype=x.dtype, device=x.device)
        return out.scatter_(-1, flat, 1.0)

    def extra_repr(self) -> str:
        return (f"{super().extra_repr()}, n_tilings={self.n_tilings}, n_tiles={list(self.n_tiles)}, "
                f"output={self.output!r}")
