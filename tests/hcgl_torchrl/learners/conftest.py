"""Independent references for the learner tests: the exact LQR return and the Riccati optimum,
and hand-built induced data (one decision per episode) for the black-box learners."""
from types import SimpleNamespace

import numpy as np
import pytest

from envs.lqr import linear_policy_return
from envs.lqr import riccati_gain as lqr_riccati_gain
import scipy.linalg
import torch
from tensordict import TensorDict

from hcgl_torchrl.induced import InducedData


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Single-threaded torch inside these tests (2 threads on the shared 2-core box ran them ~15x
    slower); restored afterwards."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def lqr_moments(W, std, T, gamma=0.9, x0=10.0, dim=2):
    """Exact finite-horizon expected return of ``u = W' x + diag(std) eps`` on ``x' = x + u``,
    ``r = -x'x - u'u`` (A = B = Q = R = I) from the fixed start ``x0``, by propagating the state mean
    ``m_t`` and covariance ``S_t``:

    ``E[r_t] = -(m'm + tr S) - (m'M'Mm + tr(M'M S) + sum std^2)`` with ``M = W'``;
    ``m_{t+1} = F m``, ``S_{t+1} = F S F' + diag(std^2)``, ``F = I + M``.

    ``W``: ``[..., dim, dim]`` (autograd-able).  Returns ``(J [...], C [..., dim, dim])`` with
    ``C = sum_t E[x_t x_t']`` (for the trajectory Fisher matrix).
    """
    M = W.transpose(-1, -2)
    I = torch.eye(dim, dtype=W.dtype)
    F = I + M
    noise = torch.diag_embed(torch.as_tensor(std, dtype=W.dtype).expand(dim) ** 2)
    m = torch.full((*W.shape[:-2], dim, 1), x0, dtype=W.dtype)
    S = torch.zeros(*W.shape[:-2], dim, dim, dtype=W.dtype)
    J = torch.zeros(W.shape[:-2], dtype=W.dtype)
    C = torch.zeros_like(S)
    MtM = M.transpose(-1, -2) @ M
    for t in range(T):
        mm = m @ m.transpose(-1, -2)
        xQx = (m * m).sum((-1, -2)) + torch.diagonal(S, dim1=-2, dim2=-1).sum(-1)
        uRu = (mm * MtM).sum((-1, -2)) + (MtM * S).sum((-1, -2)) + torch.diagonal(noise).sum()
        J = J - gamma ** t * (xQx + uRu)
        C = C + mm + S
        m = F @ m
        S = F @ S @ F.transpose(-1, -2) + noise
    return J, C


def lqr_return_det(W, T=50, gamma=0.9, x0=10.0):
    """Return of the deterministic ``u = W' x`` (``W [..., d, d]``, autograd-able) from ``x0``."""
    return linear_policy_return(W.transpose(-1, -2), x0, T, gamma)


def riccati_gain(gamma=0.9, dim=2):
    """Optimal stationary gain ``K`` (``u = -K x``) of the discounted LQR with A = B = Q = R = I."""
    eye = torch.eye(dim, dtype=torch.float64)
    return lqr_riccati_gain(eye, eye, eye, eye, gamma)


@pytest.fixture
def lqr():
    K = riccati_gain()
    return SimpleNamespace(moments=lqr_moments, J_det=lqr_return_det, K_opt=K,
                           J_opt=float(lqr_return_det(-K.T.clone())))


def bandit_data(theta, J, block="bandit", start_episode=0):
    """InducedData with one decision per episode: episode i of run r used ``theta[r, i]`` and got
    reward ``J[r, i]`` (so its return is ``J[r, i]`` for any gamma)."""
    R, n, P = theta.shape
    M = R * n
    bidx = torch.stack(torch.meshgrid(torch.arange(R), torch.arange(n), indexing="ij"), -1).reshape(M, 2)
    ep = torch.full((M,), start_episode, dtype=torch.long)
    f = torch.zeros(M, dtype=torch.bool)
    tr = TensorDict({
        "batch_index": bidx, "run": bidx[:, 0], "t": torch.zeros(M, dtype=torch.long),
        "state": torch.zeros(M, 1), "action": torch.zeros(M, 1), "reward": J.reshape(M, 1),
        "next_state": torch.zeros(M, 1), "local_terminal": f, "terminated": f, "truncated": ~f, "last": ~f,
        "n_steps": torch.ones(M, dtype=torch.long), "episode": ep, "step": torch.zeros(M, dtype=torch.long),
        "policy": TensorDict({"theta": theta.reshape(M, P)}, batch_size=[M]),
    }, batch_size=[M])
    eps = TensorDict({"batch_index": bidx, "run": bidx[:, 0], "episode": ep, "return": J.reshape(M),
                      "length": torch.ones(M, dtype=torch.long), "terminated": f, "truncated": ~f,
                      "local_terminal": f}, batch_size=[M])
    return InducedData(block, tr, eps)


@pytest.fixture
def bandit():
    return bandit_data
