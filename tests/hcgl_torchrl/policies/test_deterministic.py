"""Deterministic policies by hand, per-row parameters, and the black-box wrapper's carried theta."""
import math

import pytest
import torch

from hcgl_torchrl.blocks.base import Carried
from hcgl_torchrl.policies import BlackBoxPolicy, DiagonalGaussianDistribution, LinearPolicy, ProportionalPolicy


def test_linear_policy_by_hand():
    W = torch.tensor([[[1.0, 2.0], [3.0, 4.0]], [[0.0, -1.0], [1.0, 0.0]]])  # [R=2, f=2, k=2]
    pol = LinearPolicy(2, 2, n_runs=2, weights=W)
    x = torch.tensor([[[1.0, 1.0]], [[2.0, 3.0]]])                          # [R, E=1, d]
    # u = W' x: run 0 -> (1 + 3, 2 + 4); run 1 -> (3, -2)
    assert pol(x).tolist() == [[[4.0, 6.0]], [[3.0, -2.0]]]
    assert pol.get_params().tolist() == [[1, 2, 3, 4], [0, -1, 1, 0]]
    theta = pol.get_params().unsqueeze(1)                                   # [R, 1, P]
    torch.testing.assert_close(pol.act_with(x, theta), pol(x))


def test_linear_policy_with_features():
    pol = LinearPolicy(1, 1, features=lambda x: torch.cat([torch.ones_like(x), x, x * x], -1),
                       weights=[[1.0], [2.0], [3.0]])
    assert pol.n_features == 3
    assert pol(torch.tensor([[[2.0]]])).item() == 1 + 4 + 12


def test_proportional_policy_forces_a_positive_gain():
    pol = ProportionalPolicy(2, 1, gains=[[-2.0], [0.5]], n_runs=2, features=lambda e: e[..., :1])
    e = torch.tensor([[[0.3, 50.0]], [[-0.4, 10.0]]])  # (heading error, distance)
    torch.testing.assert_close(pol(e), torch.tensor([[[0.6]], [[-0.2]]]))
    torch.testing.assert_close(pol.act_with(e, torch.tensor([[[-1.0]], [[1.0]]])), torch.tensor([[[0.3]], [[-0.4]]]))
    with pytest.raises(ValueError, match="out_dim"):
        ProportionalPolicy(2, 1)


def test_black_box_policy_draws_theta_where_episodes_begin():
    R, E = 2, 3
    dist = DiagonalGaussianDistribution(torch.zeros(4), 1.0, n_runs=R, seed=0)
    bb = BlackBoxPolicy(LinearPolicy(2, 2, n_runs=R), dist)
    assert bb.carried() == {"theta": Carried((4,), torch.float64)}
    old = torch.full((R, E, 4), 7.0, dtype=torch.float64)
    mask = torch.tensor([[True, False, True], [False, False, True]]).unsqueeze(-1)
    st = bb.begin_episode({"theta": old}, mask)
    th = st["theta"]
    assert torch.equal(th[~mask[..., 0]], old[~mask[..., 0]])
    assert not (th[mask[..., 0]] == 7.0).any()
    x = torch.randn(R, E, 2, dtype=torch.float64)
    want = torch.einsum("rei,reij->rej", x, th.reshape(R, E, 2, 2))  # u = W' x with each env's own W
    torch.testing.assert_close(bb.act(x, st), want)
    # the control block's dry run: batch [1], R > 1 -> run 0's mean
    dry = bb.begin_episode({"theta": torch.zeros(1, 4, dtype=torch.float64)}, torch.ones(1, 1, dtype=torch.bool))
    assert dry["theta"].shape == (1, 4) and bb.act(torch.zeros(1, 2), dry).shape == (1, 2)


def test_black_box_policy_rejects_mismatched_sizes():
    with pytest.raises(ValueError, match="4 parameters"):
        BlackBoxPolicy(LinearPolicy(3, 1), DiagonalGaussianDistribution(torch.zeros(4), 1.0))
    assert math.isclose(float(BlackBoxPolicy(LinearPolicy(1, 1), DiagonalGaussianDistribution([2.0], 1.0))(
        torch.tensor([[3.0]]))), 6.0)
