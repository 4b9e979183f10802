"""CSI: Cascaded Supervised Inverse Reinforcement Learning (Klein, Piot, Geist, Pietquin, ECML 2013;
thesis §2.4 and §5.6.3), for finite (binned) actions.

1. **Classification.** A score-based multi-class classifier ``q(s, a) = w_a' f(s)`` (state features
   ``f`` crossed with a one-hot action, ``w [F, A]``) trained on the expert pairs ``(s_i, a_i)`` with the
   structured large-margin criterion (:func:`~.common.large_margin`); its greedy policy is
   ``pi_C(s) = argmax_a q(s, a)``.  Klein et al. read ``q`` as the optimal action-value function of
   some reward for which the expert's policy is optimal.
2. **Reward targets** by the inverted Bellman equation on every expert transition:
   ``r_i = q(s_i, a_i) - gamma q(s'_i, pi_C(s'_i))`` (``- 0`` when the transition ended the episode).
3. **Heuristic** (CSI §4, the case of expert-only data): for each expert state and every other action
   ``a != a_i`` a sample ``(s_i, a, r_min)`` with ``r_min = min_i r_i - 1``.
4. **Regression** of a linear reward ``R(s, a) = omega' phi(s, a)`` on all samples by ridge least
   squares (``ridge``; 1e-5 *(orig ReLe)*).  The heuristic samples use ``phi`` at the bin centre of
   ``a``; for state-only features they share the expert sample's regressors.

The normal equations are accumulated bin by bin (``A += Phi_a' Phi_a``), so the ``M (A - 1)``
heuristic samples are never materialised.  For state-only reward features (:class:`irl.StateFeatures`,
the thesis' tiles) a heuristic sample has its expert sample's regressors and every expert step is one
for each of the ``A - 1`` other bins, so the heuristic block is ``(A - 1) Phi' Phi`` and its right-hand
side ``(A - 1) r_min Phi' 1``: computed once, not ``A - 1`` times over the ``[M, K]`` features (at 90k
steps and 400 tiles the bin loop costs ~130 GFlop).  The classifier's scores are ``f(s) [M, F] @ w [F, A]``,
never the ``[M A, F A]`` state-action design matrix of the paper (and of ReLe's ``CSI.h``).  Memory
is ``O(M (F + K + A))`` for ``M`` expert steps.  The classifier's scores go through
:class:`~.common.StepMatrix`, its subgradient through running per-action feature sums (``_LabelSums``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch

from ..features import StateFeatures
from .common import ActionBins, StepData, StepMatrix, large_margin

__all__ = ["CSIResult", "csi", "csi_reward_targets", "ridge_regression"]


@dataclass
class CSIResult:
    """``omega [K]`` (the regressed reward weights), ``w [F, A]`` (the classifier), the reward targets
    ``r_hat [M]``, ``r_min``, the classifier's training accuracy and its large-margin objective."""

    omega: torch.Tensor
    w: torch.Tensor
    r_hat: torch.Tensor
    r_min: float | None
    accuracy: float
    objective: float
    info: dict = field(default_factory=dict)


def csi_reward_targets(q: torch.Tensor, q_next: torch.Tensor, label: torch.Tensor, terminal: torch.Tensor,
                       gamma: float) -> torch.Tensor:
    """``r_i = q(s_i, a_i) - gamma max_a q(s'_i, a)`` (0 bootstrap at a terminal step); ``q, q_next [M, A]``."""
    v_next = torch.where(terminal, 0.0, q_next.max(1).values)
    return q.gather(1, label.long().unsqueeze(1))[:, 0] - float(gamma) * v_next


def ridge_regression(A: torch.Tensor, b: torch.Tensor, ridge: float) -> torch.Tensor:
    """``(A + ridge I)^-1 b`` for the accumulated normal equations ``A = X'X``, ``b = X'y``."""
    K = A.shape[0]
    return torch.linalg.solve(A + float(ridge) * torch.eye(K, dtype=A.dtype), b)


class _LabelSums:
    """``F_s' onehot(a) [F, A]`` (the per-action sums of the classifier's features) for the successive
    loss-augmented labelings ``a [M]`` of the Pegasos steps.  After the first step it is updated by the
    rows whose label changed (about a fifth of the 90k ship steps per step at N = 300), not recomputed
    over all ``M`` rows: the subgradient ``F_s' (onehot(a) - onehot(a_E))`` costs ``O(changed F)``.
    A running sum, so equal to the direct product to round-off."""

    def __init__(self, X: StepMatrix, F_s: torch.Tensor, onehot):
        self.X, self.F_s, self.onehot, self.a, self.S = X, F_s, onehot, None, None

    def __call__(self, a: torch.Tensor) -> torch.Tensor:
        if self.a is None:
            self.S = self.X.rmatvec(self.onehot(a)).T.contiguous()               # [A, F]
        else:
            ch = (a != self.a).nonzero()[:, 0]
            rows = self.F_s[ch]
            self.S.index_add_(0, a[ch], rows).index_add_(0, self.a[ch], rows, alpha=-1.0)
        self.a = a
        return self.S.T


def csi(data: StepData, class_features, reward_features, bins: ActionBins, gamma: float, lam: float = 1e-3,
        iterations: int = 300, ridge: float = 1e-5, heuristic: bool = True) -> CSIResult:
    """CSI on the expert steps ``data`` (see the module docstring).

    Args:
        class_features: state features ``f`` of the classifier (``[..., d] -> [..., F]``).
        reward_features: ``phi(x, u, x') -> [..., K]`` (e.g. :class:`irl.StateFeatures`).
        bins: the action bins (the labels of ``data`` are bin indices).
        gamma: discount of the inverted Bellman equation.
        lam, iterations: the large-margin classifier's L2 weight and subgradient steps.
        ridge: L2 weight of the reward regression.
        heuristic: add the ``r_min`` samples for the non-expert actions (CSI §4).
    """
    if not 0 < float(gamma) <= 1:
        raise ValueError(f"csi: gamma must be in (0, 1], got {gamma!r}")
    A_n = bins.n
    if int(data.label.max()) >= A_n or int(data.label.min()) < 0:
        raise ValueError(f"csi: labels must be bin indices in [0, {A_n}), got [{int(data.label.min())}, "
                         f"{int(data.label.max())}]")
    F_s = class_features(data.x).to(torch.float64)                                # [M, F]
    F_n = class_features(data.x_next).to(torch.float64)
    F = F_s.shape[1]
    onehot = lambda a: torch.nn.functional.one_hot(a, A_n).to(torch.float64)  # noqa: E731
    y1 = onehot(data.label)

    X = StepMatrix(F_s)
    sums, S_y = _LabelSums(X, F_s, onehot), X.rmatvec(y1)
    w, obj, _ = large_margin(X.matvec, lambda a_star: sums(a_star) - S_y, data.label, (F, A_n), lam, iterations)
    del X
    q, q_next = F_s @ w, F_n @ w
    acc = float((q.argmax(1) == data.label).double().mean())
    r_hat = csi_reward_targets(q, q_next, data.label, data.terminal, gamma)
    del F_s, F_n, q_next

    r_min = float(r_hat.min()) - 1.0 if heuristic else None
    centers = bins.centers
    phi_e = reward_features(data.x, data.u, data.x_next).to(torch.float64)       # [M, K]
    AtA, Atb = phi_e.T @ phi_e, phi_e.T @ r_hat
    if heuristic and isinstance(reward_features, StateFeatures):   # u is not read: one block (docstring)
        AtA += (A_n - 1) * AtA
        Atb += (A_n - 1) * r_min * phi_e.sum(0)
    elif heuristic:
        for j in range(A_n):                                   # the other actions, one bin at a time
            other = data.label != j
            if not bool(other.any()):
                continue
            u_j = torch.full_like(data.u[other], float(centers[j]))
            phi_j = reward_features(data.x[other], u_j, data.x_next[other]).to(torch.float64)
            AtA += phi_j.T @ phi_j
            Atb += phi_j.sum(0) * r_min
    omega = ridge_regression(AtA, Atb, ridge)
    return CSIResult(omega, w, r_hat, r_min, acc, obj, {"n_steps": data.n_steps, "class_features": F})
