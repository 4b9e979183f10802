"""Per-trajectory MLE (thesis §5.2.1): exact recovery of noiseless linear policies; the Gaussian fit;
clear errors for under-determined trajectories and too few trajectories."""
import pytest
import torch

from hcgl_torchrl.features import PolynomialBasis
from irl import DemonstrationError, Demonstrations, DiagonalGainModel, LinearFeatureModel
from irl.phase1 import fit_gaussian, mle_params
from irl_helpers import lqr_rollout


def test_noiseless_diagonal_gains_are_recovered_exactly():
    theta = torch.tensor([[-0.5, -0.6], [-0.45, -0.7], [-0.52, -0.61]], dtype=torch.float64)
    d = Demonstrations.from_tensordict(lqr_rollout(theta, start="uniform")[0])
    torch.testing.assert_close(mle_params(DiagonalGainModel(2), d), theta, rtol=0, atol=1e-12)


def test_noiseless_linear_policy_in_features_is_recovered_exactly():
    """u = W' f(x) with quadratic features of random states, W different per trajectory, batched [2, 4]."""
    g = torch.Generator().manual_seed(1)
    f = PolynomialBasis.generate(2, in_dim=2)
    model = LinearFeatureModel(2, in_dim=2, features=f)
    x = torch.randn(2, 4, 30, 2, generator=g, dtype=torch.float64)
    theta = torch.randn(2, 4, model.n_params, generator=g, dtype=torch.float64)
    u = model.mean(x, theta.unsqueeze(-2))
    d = Demonstrations(x, u, x)
    # any (scalar) action std gives the same MLE
    for std in (1.0, 0.01):
        torch.testing.assert_close(mle_params(model, d, std), theta, rtol=0, atol=1e-9)


def test_collinear_trajectory_is_named():
    x = torch.ones(3, 5, 2, dtype=torch.float64)          # x1 == x2 at every step: W is not identifiable
    x[0] = torch.randn(5, 2, dtype=torch.float64)
    d = Demonstrations(x, x[..., :1], x)
    with pytest.raises(DemonstrationError, match=r"trajectory 1 .* do not determine the 2 policy parameters.*rank 1"):
        mle_params(LinearFeatureModel(1, in_dim=2), d)


def test_gaussian_fit_and_too_few_trajectories():
    theta = torch.randn(50, 3, dtype=torch.float64)
    mu, cov = fit_gaussian(theta)
    torch.testing.assert_close(mu, theta.mean(0))
    torch.testing.assert_close(cov, torch.cov(theta.T, correction=0))
    with pytest.raises(DemonstrationError, match=r"3 trajectories for 3 policy parameters.*N > P"):
        fit_gaussian(theta[:3])
    with pytest.raises(DemonstrationError, match="covariance is singular"):
        fit_gaussian(torch.cat([theta, theta[:, :1]], 1))


def test_minimum_norm_fit_of_collinear_trajectories():
    """x1 == x2 at every step and u = 3 x1: the MLE is any W with W1 + W2 = 3; the minimum-norm one is
    [1.5, 1.5] (closed form).  The well-posed trajectory keeps its exact MLE."""
    g = torch.Generator().manual_seed(2)
    x = torch.linspace(0.5, 2.0, 6, dtype=torch.float64).reshape(1, 6, 1).expand(2, 6, 2).clone()
    x[0] = torch.randn(6, 2, generator=g, dtype=torch.float64)
    W0 = torch.tensor([0.7, -1.2], dtype=torch.float64)
    u = torch.stack([x[0] @ W0, 3.0 * x[1, :, 0]]).unsqueeze(-1)
    d = Demonstrations(x, u, x)
    model = LinearFeatureModel(1, in_dim=2)
    from irl.phase1 import normal_equations, rank_deficient

    assert rank_deficient(normal_equations(model, d)[0]).tolist() == [False, True]
    theta = mle_params(model, d, singular="pinv")
    torch.testing.assert_close(theta[0], W0, rtol=0, atol=1e-12)
    torch.testing.assert_close(theta[1], torch.tensor([1.5, 1.5], dtype=torch.float64), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="singular must be one of"):
        mle_params(model, d, singular="lstsq")


def test_factored_normal_equations_equal_the_design_sums():
    """The LinearFeatureModel shortcut (A = F'F (x) Sigma^-1) against the sums over the design tensor
    Psi_t written out, with a full action covariance and a ragged mask."""
    from irl.phase1 import normal_equations

    g = torch.Generator().manual_seed(3)
    model = LinearFeatureModel(2, features=PolynomialBasis.generate(2, in_dim=3))
    x = torch.randn(2, 4, 7, 3, generator=g, dtype=torch.float64)
    u = torch.randn(2, 4, 7, 2, generator=g, dtype=torch.float64)
    mask = torch.ones(2, 4, 7, dtype=torch.bool)
    mask[0, 1, 4:] = False
    cov = torch.tensor([[0.5, 0.2], [0.2, 0.3]], dtype=torch.float64)
    A, b, c = normal_equations(model, Demonstrations(x, u, x, mask=mask), cov)
    psi = model.design(x) * mask[..., None, None]
    prec, um = torch.linalg.inv(cov), u * mask.unsqueeze(-1)
    torch.testing.assert_close(A, torch.einsum("...tup,uv,...tvq->...pq", psi, prec, psi), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(b, torch.einsum("...tup,uv,...tv->...p", psi, prec, um), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(c, torch.einsum("...tu,uv,...tv->...", um, prec, um), rtol=1e-12, atol=1e-12)
