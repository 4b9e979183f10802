"""Shared pieces of the classification-based baselines: action bins, flat step data, and the
structured large-margin classifier both CSI and SCIRL train.

* :class:`ActionBins`: ``n`` uniformly spaced bins over ``[low, high]`` (thesis §5.6.3: "Since CSI and
  SCIRL are not able to deal with continuous actions, we have used 10 uniformly spaced actions bins");
  an action's label is the bin it falls in (clamped into the range), its representative the bin centre.
* :func:`step_data`: the valid steps of :class:`~irl.data.Demonstrations` as flat ``[M]`` tensors, with
  each step's trajectory, time index and whether it ended its episode by termination (no bootstrap).
* :func:`large_margin`: the structured large-margin criterion of Taskar et al. (2005) as Klein et al.
  use it (SCIRL eq. 6, CSI §3.1):

      J(theta) = 1/M sum_i [ max_a (q_theta(i, a) + l(i, a)) - q_theta(i, a_i) ] + lam/2 ||theta||^2,

  with a score linear in ``theta`` (``q_theta(i, a) = theta' psi(i, a)``) and the margin ``l(i, a) = 1``
  for ``a != a_i``, 0 for the expert's action.  Minimised by full-batch subgradient descent with the
  Pegasos step ``1 / (lam k)`` and projection onto the ball ``||theta|| <= 1 / sqrt(lam)`` that holds
  the minimiser (Shalev-Shwartz et al. 2007); the iterate of lowest objective is returned.  Klein et
  al. minimise the same criterion by subgradient descent (their step rule is not given).
* :class:`StepMatrix`: an ``[M, K]`` matrix used only through ``X @ v`` and ``X' c``, the two products
  every Pegasos step of CSI and SCIRL makes.  Each is a memory-bound pass over ``M K`` numbers (90k steps
  x 400 features at N = 300 ship trajectories); tile features leave SCIRL's feature expectations mostly
  zeros (about 3 % nonzero on the ship), so a mostly-zero matrix is kept as its nonzeros and each
  product costs ``O(nnz)``.  A dense one keeps a contiguous copy of ``X'`` (the transposed product on the
  ``[M, K]`` layout was 2-5x slower).  Same sums in another order: equal to round-off.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import DemonstrationError

__all__ = ["ActionBins", "StepData", "step_data", "StepMatrix", "large_margin"]


@dataclass(frozen=True)
class ActionBins:
    """``n`` uniform bins over ``[low, high]`` of a scalar action."""

    low: float
    high: float
    n: int = 10

    def __post_init__(self):
        if not (isinstance(self.n, int) and self.n >= 2):
            raise ValueError(f"ActionBins: n must be an int >= 2, got {self.n!r}")
        if not float(self.high) > float(self.low):
            raise ValueError(f"ActionBins: high ({self.high}) must exceed low ({self.low})")

    @property
    def width(self) -> float:
        return (float(self.high) - float(self.low)) / self.n

    @property
    def centers(self) -> torch.Tensor:
        """``[n]`` bin centres ``low + (j + 1/2) w``."""
        return float(self.low) + (torch.arange(self.n, dtype=torch.float64) + 0.5) * self.width

    def label(self, u: torch.Tensor) -> torch.Tensor:
        """Bin index ``floor((u - low) / w)`` clamped into ``[0, n - 1]`` (``u [...]`` or ``[..., 1]``)."""
        if u.ndim and u.shape[-1] == 1:
            u = u[..., 0]
        return ((u.to(torch.float64) - float(self.low)) / self.width).floor().clamp(0, self.n - 1).long()


@dataclass
class StepData:
    """Flat expert steps ``[M]``: ``x``, ``u``, ``x_next`` (``[M, d]``), ``label`` (action bin), ``traj``,
    ``t`` (trajectory and time index), ``terminal`` (the step ended its episode by termination: the
    next state has no value)."""

    x: torch.Tensor
    u: torch.Tensor
    x_next: torch.Tensor
    label: torch.Tensor
    traj: torch.Tensor
    t: torch.Tensor
    terminal: torch.Tensor
    n_trajectories: int

    @property
    def n_steps(self) -> int:
        return int(self.label.numel())


def step_data(demos, bins: ActionBins, terminated: torch.Tensor | None = None) -> StepData:
    """Flatten ``demos`` (``[N, T]``, no extra leading dimensions) into :class:`StepData`.

    ``terminated [N]`` says which trajectories ended by termination (the last step's next state is
    absorbing); ``None`` treats every trajectory's last step as terminal."""
    if demos.observation.ndim != 3:
        raise DemonstrationError(f"step_data: demonstrations must be [N, T, d] (one data set), got "
                                 f"{list(demos.observation.shape)}")
    if demos.action_dim != 1:
        raise DemonstrationError(f"CSI / SCIRL bin a scalar action; the demonstrations from {demos.source} have "
                                 f"actions of size {demos.action_dim}")
    N, T = demos.mask.shape
    if terminated is None:
        terminated = torch.ones(N, dtype=torch.bool)
    terminated = torch.as_tensor(terminated, dtype=torch.bool).reshape(-1)
    if terminated.numel() != N:
        raise DemonstrationError(f"step_data: terminated must have one flag per trajectory ({N}), got "
                                 f"{terminated.numel()}")
    m = demos.mask
    last = torch.zeros_like(m)
    last[torch.arange(N), demos.lengths - 1] = True
    traj = torch.arange(N).unsqueeze(1).expand(N, T)[m]
    t = torch.arange(T).unsqueeze(0).expand(N, T)[m]
    return StepData(demos.observation[m], demos.action[m], demos.next_observation[m], bins.label(demos.action[m]),
                    traj, t, (last & terminated.unsqueeze(1))[m], N)


class StepMatrix:
    """``X [M, K]`` (float64) for the products ``matvec(v) = X @ v`` and ``rmatvec(c) = X' c`` (``v [K]`` or
    ``[K, A]``, ``c [M]`` or ``[M, A]``); stored by its nonzeros when at most ``sparse_below`` of the
    entries are nonzero (module docstring)."""

    def __init__(self, X: torch.Tensor, sparse_below: float = 0.25):
        if X.ndim != 2:
            raise ValueError(f"StepMatrix: X must be [M, K], got shape {list(X.shape)}")
        X = X.to(torch.float64)
        self.shape = tuple(X.shape)
        nz = X != 0
        self.sparse = int(nz.sum()) <= float(sparse_below) * X.numel()
        if self.sparse:
            self.rows, self.cols = nz.nonzero(as_tuple=True)
            self.vals = X[self.rows, self.cols]
        else:
            self.X, self.Xt = X, X.T.contiguous()

    def _scatter(self, n, idx, vals, other, v):
        w = vals if v.ndim == 1 else vals.unsqueeze(1)
        return torch.zeros((n,) + tuple(v.shape[1:]), dtype=torch.float64).index_add_(0, idx, w * v[other])

    def matvec(self, v: torch.Tensor) -> torch.Tensor:
        """``X @ v``."""
        if not self.sparse:
            return self.X @ v
        return self._scatter(self.shape[0], self.rows, self.vals, self.cols, v)

    def rmatvec(self, c: torch.Tensor) -> torch.Tensor:
        """``X' c``."""
        if not self.sparse:
            return self.Xt @ c
        return self._scatter(self.shape[1], self.cols, self.vals, self.rows, c)


def large_margin(scores, psi_diff, labels: torch.Tensor, dim, lam: float = 1e-3, iterations: int = 300,
                 theta0=None):
    """Minimise the structured large-margin criterion (module docstring) by Pegasos subgradient steps.

    Args:
        scores: ``theta [*dim] -> q [M, A]`` (linear in ``theta``).
        psi_diff: ``(a_star [M]) -> sum_i (psi(i, a_star_i) - psi(i, a_i)) [*dim]``.
        labels: the expert's actions ``a_i [M]`` (bin indices).
        dim: shape of ``theta``.
        lam: L2 weight ``lambda > 0``.
        iterations: subgradient steps.
        theta0: start (zeros by default).

    Returns ``(theta, objective, history)``: the iterate with the lowest objective, its value, and the
    objective at every iterate (``[iterations + 1]``)."""
    if not lam > 0:
        raise ValueError(f"large_margin: lam must be > 0 (the Pegasos step is 1 / (lam k)), got {lam!r}")
    theta = torch.zeros(dim, dtype=torch.float64) if theta0 is None else theta0.clone().to(torch.float64)
    lab = labels.long().unsqueeze(1)
    radius = 1.0 / lam ** 0.5
    best, best_j, hist = theta.clone(), float("inf"), []
    margin = None
    for k in range(int(iterations) + 1):
        q = scores(theta)                                                         # [M, A]
        M = q.shape[0]
        if lab.shape[0] != M:
            raise ValueError(f"large_margin: {lab.shape[0]} labels for {M} scored samples")
        if margin is None:                                   # l(i, a): built once, the same every step
            margin = torch.ones_like(q)
            margin.scatter_(1, lab, 0.0)
        aug = q + margin
        a_star = aug.argmax(1)
        j = float((aug.gather(1, a_star.unsqueeze(1)) - q.gather(1, lab)).mean()
                  + 0.5 * lam * (theta * theta).sum())
        hist.append(j)
        if j < best_j:
            best, best_j = theta.clone(), j
        if k == int(iterations):
            break
        g = psi_diff(a_star) / M + lam * theta
        theta = theta - g / (lam * (k + 1))
        n = float(theta.norm())
        if n > radius:
            theta = theta * (radius / n)
    return best, best_j, torch.tensor(hist, dtype=torch.float64)

