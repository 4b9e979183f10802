"""LQR: the rollout return of a linear policy equals the closed-form (discrete Lyapunov) value."""
import numpy as np
import pytest
import scipy.linalg
import torch
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import check_env_specs

from envs import LQREnv, LQRParams, lqr_irl_matrices


@pytest.mark.parametrize("batch", [[1], [64], [3, 5]])
def test_specs(batch):
    check_env_specs(LQREnv(batch, seed=0))
    check_env_specs(LQREnv(batch, seed=0, dim=3, start="uniform"))


def _closed_form_return(A, B, Q, R, K, x0, gamma, H):
    """J_H = -x0'(P - gamma^H M^H' P M^H) x0 with P = gamma M'PM + Q + K'RK, M = A - BK."""
    M = A - B @ K
    C = Q + K.T @ R @ K
    P = scipy.linalg.solve_discrete_lyapunov(np.sqrt(gamma) * M.T, C)
    MH = np.linalg.matrix_power(M, H)
    return -x0 @ (P - gamma**H * MH.T @ P @ MH) @ x0


@pytest.mark.parametrize("dim", [2, 3])
def test_linear_policy_return_matches_lyapunov(dim):
    rng = np.random.default_rng(dim)
    A = np.eye(dim) + 0.1 * rng.standard_normal((dim, dim))
    B = np.eye(dim) + 0.1 * rng.standard_normal((dim, dim))
    Q = np.diag(rng.uniform(0.5, 1.5, dim))
    R = np.diag(rng.uniform(0.1, 0.5, dim))
    K = 0.5 * np.eye(dim)
    env = LQREnv([2, 3], params=LQRParams(dim=dim, A=A, B=B, Q=Q, R=R), dtype=torch.float64, seed=0)
    Kt = torch.as_tensor(K)
    policy = TensorDictModule(lambda x: -x @ Kt.T, in_keys=["observation"], out_keys=["action"])
    td = env.rollout(50, policy=policy)
    gammas = 0.9 ** torch.arange(50, dtype=torch.float64)
    J = (td["next", "reward"].squeeze(-1) * gammas).sum(-1)
    expected = _closed_form_return(A, B, Q, R, K, np.full(dim, 10.0), 0.9, 50)
    torch.testing.assert_close(J, torch.full((2, 3), expected, dtype=torch.float64), rtol=1e-10, atol=0)
    # horizon: the 50th step is truncated, never terminated
    assert td["next", "truncated"][..., -1, 0].all() and not td["next", "truncated"][..., :-1, :].any()
    assert not td["next", "terminated"].any()


def test_irl_family():
    Qk, Rk = lqr_irl_matrices(3)
    assert torch.equal(torch.diagonal(Qk[1]), torch.tensor([0.1, 0.9, 0.1], dtype=torch.float64))
    assert torch.equal(torch.diagonal(Rk[1]), torch.tensor([0.9, 0.1, 0.9], dtype=torch.float64))
    assert (Qk[0] - torch.diag(torch.diagonal(Qk[0]))).abs().max() == 0
    Q, R = lqr_irl_matrices(2, [0.3, 0.7])
    torch.testing.assert_close(torch.diagonal(Q), torch.tensor([0.3 * 0.9 + 0.7 * 0.1, 0.3 * 0.1 + 0.7 * 0.9],
                                                              dtype=torch.float64))
    env = LQREnv([1], dim=2, dtype=torch.float64)
    x, u = torch.tensor([[1.0, 2.0]], dtype=torch.float64), torch.tensor([[0.5, -1.0]], dtype=torch.float64)
    # k = 0: Q0 = diag(.9,.1), R0 = diag(.1,.9): -(0.9 + 0.4) - (0.025 + 0.9)
    torch.testing.assert_close(env.reward_features(x, u)[0, 0], torch.tensor(-2.225, dtype=torch.float64))


def test_uniform_start_bounds_and_seed():
    a = LQREnv([500], start="uniform", seed=3).reset()["observation"]
    b = LQREnv([500], start="uniform", seed=3).reset()["observation"]
    c = LQREnv([500], start="uniform", seed=4).reset()["observation"]
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert a.abs().max() <= 3.0 and a.abs().max() > 2.9


def test_bad_input():
    with pytest.raises(ValueError, match="LQRParams.A must be a 2x2"):
        LQREnv([1], A=[[1.0]])
    with pytest.raises(ValueError, match="start"):
        LQREnv([1], start="random")
    with pytest.raises(ValueError, match="omega must have shape"):
        lqr_irl_matrices(2, [1.0, 0.0, 0.0])


def test_riccati_gain_and_exact_return():
    """The Riccati gain is optimal: its exact infinite-horizon return beats perturbed gains, and the
    rollout-free return of a linear policy equals the Lyapunov closed form."""
    from envs.lqr import linear_policy_return, riccati_gain

    A = np.array([[1.0, 0.1], [0.0, 1.0]]); B = np.array([[0.0], [0.5]]); Q = np.eye(2); R = np.eye(1) * 0.3
    K = riccati_gain(A, B, Q, R, 0.9).numpy()
    expected = _closed_form_return(A, B, Q, R, K, np.full(2, 10.0), 0.9, 400)
    got = float(linear_policy_return(torch.as_tensor(-K), 10.0, 400, 0.9, A, B, Q, R))
    assert got == pytest.approx(expected, rel=1e-9)
    for dK in ([[0.05, 0.0]], [[0.0, -0.05]], [[-0.03, 0.02]]):
        worse = float(linear_policy_return(torch.as_tensor(-(K + np.array(dK))), 10.0, 400, 0.9, A, B, Q, R))
        assert worse < got
