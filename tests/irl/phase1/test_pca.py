"""PCA (thesis §5.2.3, Property 2): with whitening, the SOME-IRL objective omega' M'M omega -- hence its
minimiser -- is unchanged by any affine reparametrisation of the policy parameters, and redundant
parameters are projected away."""
import pytest
import torch

from irl import DemonstrationError
from irl.phase1 import PCA
from irl.phase2 import some_irl_terms
from irl.phase2.solvers import simplex_qp


def _problem(seed=0, N=300, P=3, K=3):
    g = torch.Generator().manual_seed(seed)
    theta = torch.randn(N, P, generator=g, dtype=torch.float64) @ torch.randn(P, P, generator=g, dtype=torch.float64)
    c = torch.randn(K, P, generator=g, dtype=torch.float64)
    Phi = -((theta.unsqueeze(1) - c) ** 2).sum(-1) + 0.1 * torch.randn(N, K, generator=g, dtype=torch.float64)
    return theta, Phi, g


def _objective(z, Phi, pca, with_m=False):
    mean, cov = pca.distribution()
    M, _ = some_irl_terms(z, Phi, mean, cov)
    return (M.T @ M, M) if with_m else M.T @ M


def test_whitened_objective_is_affine_invariant():
    theta, Phi, g = _problem()
    K = torch.randn(3, 3, generator=g, dtype=torch.float64) + 2 * torch.eye(3, dtype=torch.float64)
    shifted = theta @ K.T + torch.tensor([5.0, -3.0, 1.0], dtype=torch.float64)
    a, b = PCA(), PCA()
    (Qa, Ma), (Qb, Mb) = (_objective(a.fit_transform(theta), Phi, a, True),
                          _objective(b.fit_transform(shifted), Phi, b, True))
    torch.testing.assert_close(Qa, Qb, rtol=1e-9, atol=1e-12)
    wa, wb = simplex_qp(Ma), simplex_qp(Mb)                  # the same (unique, K = P) minimiser
    assert abs(wa - wb).max() < 1e-6 and (wa > 1e-3).sum() >= 2, wa          # not a vertex: a real check
    # without whitening only rigid motions keep it (the test is not vacuous)
    u, v = PCA(whiten=False), PCA(whiten=False)
    Qu, Qv = _objective(u.fit_transform(theta), Phi, u), _objective(v.fit_transform(shifted), Phi, v)
    assert not torch.allclose(Qu, Qv, rtol=1e-3)
    R, _ = torch.linalg.qr(torch.randn(3, 3, generator=g, dtype=torch.float64))
    w = PCA(whiten=False)
    torch.testing.assert_close(_objective(w.fit_transform(theta @ R.T + 1.0), Phi, w), Qu, rtol=1e-9, atol=1e-12)


def test_redundant_parameters_are_projected_away():
    theta, Phi, g = _problem(1)
    A = torch.randn(3, 2, generator=g, dtype=torch.float64)
    full = torch.cat([theta, theta @ A + 0.5], 1)            # 5 parameters, rank 3
    p = PCA()
    z = p.fit_transform(full)
    assert p.n_kept == 3 and z.shape == (300, 3) and abs(p.explained - 1) < 1e-12
    ref = PCA()
    torch.testing.assert_close(_objective(z, Phi, p), _objective(ref.fit_transform(theta), Phi, ref), rtol=1e-8,
                               atol=1e-10)
    assert PCA(0.5).fit(full).n_kept < 3
    with pytest.raises(DemonstrationError, match="span only 3 direction"):
        PCA(4).fit(full)
