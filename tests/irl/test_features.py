"""irl.features: the LQR family reproduces the environment's reward, feature returns equal the
discounted sums (also when computed a few steps at a time), and the orig pre-processing."""
import pytest
import torch

from envs.lqr import LQREnv, lqr_irl_matrices
from hcgl_torchrl.features import GaussianRBF
from irl import DemonstrationError, Demonstrations, LQRFeatures, StateFeatures, active_features, feature_returns
from irl import features as F
from irl_helpers import lqr_rollout


@pytest.mark.parametrize("dim,omega", [(2, [0.3, 0.7]), (3, [0.2, 0.7, 0.1])])
def test_lqr_features_give_the_env_reward(dim, omega):
    """sum_t gamma^t r_t of an env with Q(omega), R(omega) equals Phi' omega."""
    from tensordict.nn import TensorDictModule

    Q, R = lqr_irl_matrices(dim, omega)
    env = LQREnv([1, 4], dim=dim, Q=Q, R=R, dtype=torch.float64, seed=0, start="uniform")
    theta = torch.linspace(-0.8, -0.3, 4 * dim, dtype=torch.float64).reshape(4, dim)
    pol = TensorDictModule(lambda x: theta * x, in_keys=["observation"], out_keys=["action"])
    td = env.rollout(50, policy=pol)
    d = Demonstrations(td["observation"][0], td["action"][0], td["next", "observation"][0])
    J = (td["next", "reward"][0, ..., 0] * 0.9 ** torch.arange(50, dtype=torch.float64)).sum(-1)
    torch.testing.assert_close(feature_returns(d, LQRFeatures(dim), 0.9) @ torch.tensor(omega, dtype=torch.float64), J,
                               rtol=1e-12, atol=1e-9)
    x, u = td["observation"][0], td["action"][0]
    torch.testing.assert_close(LQRFeatures(dim)(x, u, x), env.reward_features(x, u))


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
    with pytest.raises(DemonstrationError, match="LQRFeatures do not fit"):
        feature_returns(d, LQRFeatures(3), 0.9)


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
