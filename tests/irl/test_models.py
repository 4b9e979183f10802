"""irl.models: the linear-Gaussian policy models agree with hcgl_torchrl's policies (layout, mean and
closed-form score)."""
import torch

from hcgl_torchrl.features import PolynomialBasis
from hcgl_torchrl.policies import GaussianPolicy, LinearPolicy
from irl import DiagonalGainModel, LinearFeatureModel


def test_linear_feature_model_matches_hcgl_policies():
    feats = PolynomialBasis.generate(2, in_dim=2)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(3, 5, 2, generator=g, dtype=torch.float64)
    model = LinearFeatureModel(2, in_dim=2, features=feats)
    F = model.n_features
    W = torch.randn(3, F, 2, generator=g, dtype=torch.float64)
    theta = W.reshape(3, -1)
    lin = LinearPolicy(2, 2, n_runs=3, features=feats, weights=W)
    torch.testing.assert_close(model.mean(x, theta.unsqueeze(1)), lin(x))
    gauss = GaussianPolicy(2, 2, std=[0.3, 0.7], n_runs=3, features=feats, weights=W)
    u = torch.randn(3, 5, 2, generator=g, dtype=torch.float64)
    torch.testing.assert_close(model.score(x, u, theta.unsqueeze(1), torch.tensor([0.3, 0.7])),
                               gauss.grad_log_prob(x, u))


def test_diagonal_gain_model():
    m = DiagonalGainModel(3)
    x = torch.tensor([[1.0, 2.0, 3.0]], dtype=torch.float64)
    torch.testing.assert_close(m.mean(x, torch.tensor([[-0.5, 0.5, 2.0]], dtype=torch.float64)),
                               torch.tensor([[-0.5, 1.0, 6.0]], dtype=torch.float64))
    # score of u ~ N(theta x, std^2): x (u - theta x) / std^2
    s = m.score(x, torch.zeros(1, 3, dtype=torch.float64), torch.tensor([1.0, 1.0, 1.0], dtype=torch.float64), 0.5)
    torch.testing.assert_close(s, -x * x / 0.25)
