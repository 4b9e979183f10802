"""irl.features: feature returns equal the discounted sums (also when computed a few steps at a time),
a module that does not fit the data is named, and the orig pre-processing."""
import pytest
import torch

from hcgl_torchrl.features import GaussianRBF
from irl import DemonstrationError, Demonstrations, StateFeatures, active_features, feature_returns
from irl import features as F
from irl_helpers import lqr_rollout


def test_chunked_returns_equal_one_pass(monkeypatch):
    d = Demonstrations.from_tensordict(lqr_rollout(torch.full((3, 2), -0.5, dtype=torch.float64), T=13)[0])
    rbf = StateFeatures(GaussianRBF.generate([3, 3], [-10, -10], [10, 10]))
    ref = torch.einsum("ntk,t->nk", rbf.features(d.observation), 0.95 ** torch.arange(13, dtype=torch.float64))
    monkeypatch.setattr(F, "time_chunk", lambda demos, K, budget=0: 4)          # 4 + 4 + 4 + 1 steps
    torch.testing.assert_close(feature_returns(d, rbf, 0.95), ref)
    rbf_next = StateFeatures(rbf.features, on="next")
    torch.testing.assert_close(F.step_features(d, rbf_next), rbf.features(d.next_observation))


def test_mismatched_feature_dimension_is_named():
    d = Demonstrations.from_tensordict(lqr_rollout(torch.full((2, 2), -0.5, dtype=torch.float64), T=3))
    rbf3 = StateFeatures(GaussianRBF.generate([2, 2, 2], [-1, -1, -1], [1, 1, 1]))
    with pytest.raises(DemonstrationError, match=r"do not fit the demonstrations .*observation size 2"):
        feature_returns(d, rbf3, 0.9)


def test_active_features_drops_constant_and_unseen():
    Phi = torch.tensor([[1.0, 5.0, 1e-3, 2.0], [2.0, 5.0, -1e-3, 2.00001], [3.0, 5.00001, 0.0, 2.0]],
                       dtype=torch.float64)
    a = active_features(Phi)
    assert a.mask.tolist() == [True, False, False, False]
    assert a.constant == [1, 3] and a.unseen == [2]
    torch.testing.assert_close(a.expand(torch.tensor([1.0], dtype=torch.float64)),
                               torch.tensor([1.0, 0, 0, 0], dtype=torch.float64))
    with pytest.raises(DemonstrationError, match="every reward feature is constant"):
        active_features(Phi[:, 1:])
