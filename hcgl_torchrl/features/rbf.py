"""Gaussian radial basis functions (thesis §3.11.2), batched."""
from __future__ import annotations

import math

import torch

from ._common import FeatureModule, as_box, as_int_vector, grid_points

__all__ = ["GaussianRBF", "thesis_rbf_scale"]

_GENERATE = ("GaussianRBF.generate(n_centers_per_dim, low, high, *, dims=None, in_dim=None, constant=False, "
             "margin=0.1)")


def thesis_rbf_scale(n_centers, *, low, high) -> torch.Tensor:
    r"""The thesis's width rule, "25% of overlapping between each feature" (§3.11.2):
    :math:`\sigma_i = (\max x_i - \min x_i)^2 / n_i^3`, per dimension, as a float64 vector, for
    ``n_centers`` (an int or one per dimension) over the box ``[low, high]`` (keyword-only: a list of
    counts and a list of bounds cannot be told apart by type, so the box is always named).

    This ``sigma_i`` divides the squared distance directly (:math:`e^{-(x_i - \mu_i)^2 / \sigma_i}`),
    so in the usual Gaussian form :math:`e^{-(x_i - \mu_i)^2 / (2 s_i^2)}` the standard deviation is
    :math:`s_i = \sqrt{\sigma_i / 2} = (\max x_i - \min x_i) / \sqrt{2 n_i^3}`.
    """
    sig = "thesis_rbf_scale(n_centers, *, low, high)"
    low, high = as_box("thesis_rbf_scale", low, high, sig)
    n = torch.tensor(as_int_vector("thesis_rbf_scale", "n_centers", n_centers, low.numel(), signature=sig),
                     dtype=torch.float64)
    return (high - low) ** 2 / n ** 3


# exponent beyond which exp(-q) is floored (well inside the normal range of the dtype)
_EXP_LIMIT = {torch.float32: 80.0, torch.float64: 700.0}


def _grid_axes(centers: torch.Tensor):
    """The per-dimension axes if ``centers`` is exactly ``grid_points(axes)`` with ascending axes, else None."""
    axes = [torch.unique(centers[:, i]) for i in range(centers.shape[1])]
    if math.prod(a.numel() for a in axes) != centers.shape[0] or not torch.equal(grid_points(axes), centers):
        return None
    return axes


class GaussianRBF(FeatureModule):
    r"""Gaussian RBFs :math:`\varphi_k(x) = e^{-\sum_i (x_i - \mu_{k,i})^2 / \sigma_i}` (thesis §3.11.2).

    ``scale`` is the thesis's :math:`\sigma` (and MushroomRL's ``scale``): it divides the squared
    distance, i.e. it is *twice the variance*; :attr:`sigma` gives the standard deviation
    ``sqrt(scale / 2)``.  Values lie in ``(0, 1]``, 1 exactly at a centre.  Far from a centre the value
    is floored at ``exp(-80)`` (1.8e-35) in float32 and ``exp(-700)`` (1e-304) in float64 instead of
    decaying into subnormal numbers or 0, whose CPU arithmetic takes a much slower path.

    Args:
        centers: ``[n_centers, d]`` prototypes :math:`\mu_k` (a ``[n_centers]`` vector for ``d = 1``).
        scale: ``[d]`` (shared by all centres), ``[n_centers, d]``, or a positive scalar.
        dims: input columns the features read; ``None``: the whole input.
        in_dim: size of the whole input; needed only with ``dims`` for the graph to check it.
        constant: prepend a constant feature 1 (output ``1 + n_centers`` features).

    Use :meth:`generate` for the thesis's uniform grid with its width rule.
    """

    def __init__(self, centers, scale, dims=None, in_dim=None, constant: bool = False):
        owner = "GaussianRBF"
        try:
            centers = torch.as_tensor(centers, dtype=torch.float64)
        except (TypeError, ValueError, RuntimeError):
            raise ValueError(f"{owner}: centers must be a [n_centers, d] array of numbers, got {centers!r}") from None
        if centers.ndim == 1:
            centers = centers.unsqueeze(-1)
        if centers.ndim != 2 or centers.shape[0] == 0 or centers.shape[1] == 0:
            raise ValueError(f"{owner}: centers must have shape [n_centers, d] with n_centers, d >= 1, "
                             f"got {list(centers.shape)}")
        if not torch.isfinite(centers).all():
            raise ValueError(f"{owner}: centers must be finite")
        k, d = centers.shape
        try:
            scale = torch.as_tensor(scale, dtype=torch.float64)
        except (TypeError, ValueError, RuntimeError):
            raise ValueError(f"{owner}: scale must be a positive number or array, got {scale!r}") from None
        if scale.shape not in (torch.Size([]), torch.Size([d]), torch.Size([k, d])):
            raise ValueError(f"{owner}: scale must be a scalar, shape [{d}] or [{k}, {d}], got {list(scale.shape)}")
        if not (torch.isfinite(scale).all() and (scale > 0).all()):
            raise ValueError(f"{owner}: scale must be positive and finite, got {scale.tolist()}")
        if not isinstance(constant, bool):
            raise ValueError(f"{owner}: constant must be True or False, got {constant!r}")
        super().__init__(owner, d, dims, in_dim)
        self.n_centers = k
        self.constant = constant
        self.n_features = k + int(constant)
        if scale.ndim == 0:
            scale = scale.expand(d)
        elif scale.ndim == 2 and (scale == scale[:1]).all():
            scale = scale[0]
        self.register_buffer("centers", centers.clone())
        self.register_buffer("scale", scale.clone())
        self._rebuild()

    def _rebuild(self) -> None:
        # Centres on a full row-major grid with one scale per dimension (what generate builds): the
        # exponent separates, sum_i (x_i - u_i)^2 / sigma_i, so forward computes the sum(n_i)
        # one-dimensional terms and their outer sum instead of the [..., n_centers, d] distance tensor
        # (40 terms against 800 entries for a 20 x 20 grid).  Otherwise: the direct formula.
        axes = _grid_axes(self.centers) if self.scale.ndim == 1 else None
        self._axis_sizes = None if axes is None else [int(a.numel()) for a in axes]
        if axes is not None:
            dim_of = torch.cat([torch.full((a.numel(),), i, dtype=torch.long, device=a.device)
                                for i, a in enumerate(axes)])
            self.register_buffer("_axis_values", torch.cat(axes), persistent=False)
            self.register_buffer("_axis_dim", dim_of, persistent=False)
            self.register_buffer("_axis_scale", self.scale[dim_of], persistent=False)

    @property
    def sigma(self) -> torch.Tensor:
        """Standard deviation of each Gaussian, ``sqrt(scale / 2)``."""
        return (self.scale / 2).sqrt()

    @classmethod
    def generate(cls, n_centers_per_dim, low, high, *, dims=None, in_dim=None, constant: bool = False,
                 margin: float = 0.1) -> "GaussianRBF":
        r"""A uniform grid of ``prod(n_centers_per_dim)`` Gaussians over ``[low, high]`` (thesis §3.11.2);
        ``n_centers_per_dim`` is an int (every dimension) or one per dimension, ``low`` and ``high``
        sequences with one entry per dimension.

        Width: the thesis rule :func:`thesis_rbf_scale`, ``sigma_i = (high_i - low_i)^2 / n_i^3``
        ("25% of overlapping", §3.11.2, also §5.6.3's 3x3x6x2 grid).  Centres, per dimension: ``n_i``
        evenly spaced points from ``low_i - margin * m_i`` to ``high_i + margin * m_i`` with
        ``m_i = (high_i - low_i) / n_i``, or the midpoint when ``n_i = 1``.  The default ``margin=0.1``
        is the thesis-era MushroomRL ``uniform_grid``; the thesis text only says "uniform grid", and
        ``margin=0`` puts the outer centres on ``low`` and ``high``.  Centres are ordered row-major (last
        dimension fastest; MushroomRL orders the first fastest).  Later MushroomRL releases replaced
        this width rule by ``2 * ((1 + eta) * range / n / 3)^2``; the thesis's rule is kept here.

        The order of every factory of :mod:`hcgl_torchrl.features`: sizes, then ``low, high``, then
        keyword-only ``dims``, ``in_dim`` and options.
        """
        owner = "GaussianRBF.generate"
        low, high = as_box(owner, low, high, _GENERATE)
        d = low.numel()
        n = as_int_vector(owner, "n_centers_per_dim", n_centers_per_dim, d, minimum=1, signature=_GENERATE)
        try:
            margin = float(margin)
        except (TypeError, ValueError):
            raise ValueError(f"{owner}: margin must be a number >= 0, got {margin!r}") from None
        if not margin >= 0 or margin == float("inf"):
            raise ValueError(f"{owner}: margin must be a finite number >= 0, got {margin!r}")
        axes = []
        for i, ni in enumerate(n):
            lo, hi = float(low[i]), float(high[i])
            if ni == 1:
                axes.append(torch.tensor([(lo + hi) / 2], dtype=torch.float64))
            else:
                m = margin * (hi - lo) / ni
                axes.append(torch.linspace(lo - m, hi + m, ni, dtype=torch.float64))
        scale = thesis_rbf_scale(n, low=low, high=high)
        return cls(grid_points(axes), scale, dims=dims, in_dim=in_dim, constant=constant)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self._prepare(x)
        if self._axis_sizes is not None:
            z = x.index_select(-1, self._axis_dim) - self._axis_values.to(x.dtype)  # [..., sum(n_i)]
            parts = (z.square() / self._axis_scale.to(x.dtype)).split(self._axis_sizes, dim=-1)
            q = parts[0]
            for q_i in parts[1:]:  # over the d dimensions (fixed at construction), batched
                q = (q.unsqueeze(-1) + q_i.unsqueeze(-2)).flatten(-2)
        else:
            diff = x.unsqueeze(-2) - self.centers.to(x.dtype)  # [..., n_centers, d]
            q = (diff.square() / self.scale.to(x.dtype)).sum(-1)
        # floor exp(-q) at exp(-limit): exponents past the normal range take the CPU's slow path
        # (a much slower exp, in float64 too for the 20 x 20 grid's q ~ 1e4)
        limit = _EXP_LIMIT.get(q.dtype) or -math.log(torch.finfo(q.dtype).tiny)
        phi = q.clamp(max=limit).neg_().exp_()
        if self.constant:
            phi = torch.cat([torch.ones_like(phi[..., :1]), phi], dim=-1)
        return phi

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, n_centers={self.n_centers}, constant={self.constant}"
