"""Polynomial basis (thesis §3.11.4), batched."""
from __future__ import annotations

from itertools import combinations_with_replacement

import torch

from ._common import FeatureModule, as_bounds, as_box, as_int, as_int_matrix, call_hint

__all__ = ["PolynomialBasis", "monomial_exponents"]

_GENERATE = "PolynomialBasis.generate(max_degree, low=None, high=None, *, dims=None, in_dim=None)"


def monomial_exponents(max_degree: int, d: int) -> torch.Tensor:
    """Exponents of every monomial of total degree ``<= max_degree`` in ``d`` variables, ``[k, d]`` int64.

    Graded order: degree 0 (the constant), then 1, ...; inside a degree, exponent vectors in decreasing
    lexicographic order (``x1^2, x1 x2, x2^2``), the order of MushroomRL ``PolynomialBasis.generate``.
    ``k = C(max_degree + d, d)``.
    """
    max_degree = as_int("monomial_exponents", "max_degree", max_degree, minimum=0)
    d = as_int("monomial_exponents", "d", d, minimum=1)
    rows = []
    for degree in range(max_degree + 1):
        for combo in combinations_with_replacement(range(d), degree):
            e = [0] * d
            for i in combo:
                e[i] += 1
            rows.append(e)
    return torch.tensor(rows, dtype=torch.long)


class PolynomialBasis(FeatureModule):
    r"""Monomials :math:`\varphi_k(x) = \prod_i x_i^{d_k(i)}` (thesis §3.11.4).

    Args:
        exponents: ``[n_features, d]`` non-negative integer exponents (a zero row is the constant).
        low, high: optional box; when given, each input is first mapped to ``[-1, 1]`` by
            ``(x - (low + high) / 2) / ((high - low) / 2)`` (MushroomRL's normalisation; the thesis
            uses raw state variables).
        dims: input columns the features read; ``None``: the whole input.
        in_dim: size of the whole input; needed only with ``dims`` for the graph to check it.

    ``0^0 = 1``.  Use :meth:`generate` for the full set of degree ``<= n``.
    """

    def __init__(self, exponents, low=None, high=None, dims=None, in_dim=None):
        owner = "PolynomialBasis"
        e = as_int_matrix(owner, "exponents", exponents)
        d = int(e.shape[1])
        if (low is None) != (high is None):
            raise ValueError(f"{owner}: give both low and high (to normalise to [-1, 1]) or neither")
        if low is not None:
            low, high = as_bounds(owner, low, high)
            if low.numel() == 1 and d > 1:
                low, high = low.expand(d).clone(), high.expand(d).clone()
            if low.numel() != d:
                raise ValueError(f"{owner}: low and high must have one entry per dimension ({d}), got {low.numel()}")
        super().__init__(owner, d, dims, in_dim)
        self.n_features = int(e.shape[0])
        self.normalised = low is not None
        self.register_buffer("exponents", e)
        if self.normalised:
            self.register_buffer("low", low)
            self.register_buffer("high", high)
        self._rebuild()

    def _rebuild(self) -> None:
        e = self.exponents
        self.max_degree = int(e.sum(-1).max())
        if self.normalised:
            self.register_buffer("_mid", (self.low + self.high) / 2, persistent=False)
            self.register_buffer("_half", (self.high - self.low) / 2, persistent=False)
        # position of x_i^{e_k,i} in the flattened [d, max_degree + 1] table of powers
        pick = torch.arange(self.d, device=e.device) * (self.max_degree + 1) + e
        self.register_buffer("_pick", pick.reshape(-1), persistent=False)

    @classmethod
    def generate(cls, max_degree, low=None, high=None, *, dims=None, in_dim=None) -> "PolynomialBasis":
        r"""All monomials of total degree ``<= max_degree`` (:func:`monomial_exponents` order); the
        constant is always included (§3.11.4).  For ``d = 2``, degree 2: ``1, x1, x2, x1^2, x1 x2, x2^2``,
        the set the thesis lists (it writes it highest degree first).

        ``low, high`` (optional, sequences with one entry per dimension) normalise each input to
        ``[-1, 1]`` first.  The number of variables ``d`` comes from ``low``/``high``, from ``dims``
        (``len(dims)``) or, reading the whole input, from ``in_dim``; where more than one is given they
        must agree (a one-entry box is broadcast to the others).  The order of every factory of
        :mod:`hcgl_torchrl.features`: sizes, then ``low, high``, then keyword-only ``dims``, ``in_dim``.
        """
        owner = "PolynomialBasis.generate"
        n = as_int(owner, "max_degree", max_degree, minimum=0, signature=_GENERATE)
        sizes = {}
        if dims is not None:
            if not hasattr(dims, "__len__"):
                raise ValueError(f"{owner}: dims must be a sequence of input column indices, got {dims!r}")
            sizes["dims"] = len(dims)
        elif in_dim is not None:
            sizes["in_dim"] = as_int(owner, "in_dim", in_dim, minimum=1, signature=_GENERATE)
        if (low is None) != (high is None):
            raise ValueError(f"{owner}: give both low and high (to normalise to [-1, 1]) or neither, got low={low!r}, "
                             f"high={high!r}{call_hint(_GENERATE)}")
        if low is not None:
            lo, _ = as_box(owner, low, high, _GENERATE)
            if lo.numel() > 1 or not sizes:  # a one-entry box is broadcast to the other sizes
                sizes["low/high"] = lo.numel()
        if not sizes:
            raise ValueError(f"{owner}: give in_dim (or low/high, or dims) to set the number of variables"
                             f"{call_hint(_GENERATE)}")
        if len(set(sizes.values())) > 1:
            raise ValueError(f"{owner}: the number of variables disagrees: {sizes}")
        d = next(iter(sizes.values()))
        return cls(monomial_exponents(n, d), low=low, high=high, dims=dims, in_dim=in_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self._prepare(x)
        if self.normalised:
            x = (x - self._mid.to(x.dtype)) / self._half.to(x.dtype)
        # powers[..., i, p] = x_i^p for p = 0..max_degree, by repeated products (exact for small ints)
        powers = torch.cat([torch.ones_like(x).unsqueeze(-1),
                            x.unsqueeze(-1).expand(*x.shape, self.max_degree)], dim=-1).cumprod(-1)
        # pick x_i^{e_k,i} for every feature k and dimension i, then multiply over i
        picked = powers.flatten(-2).index_select(-1, self._pick).unflatten(-1, (self.n_features, self.d))
        return picked.prod(-1)

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, max_degree={self.max_degree}, normalised={self.normalised}"
