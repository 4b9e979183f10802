"""CSI and SCIRL on a tiny deterministic chain where the answers are worked out by hand.

Chain: states 0..4 on a line, actions left (u = -0.5, bin 0) / right (u = +0.5, bin 1) of two bins over
[-1, 1]; the expert goes right from 0 and the episode terminates on entering state 4.  The true reward
is +1 on the step that enters the goal (from state 3), 0 elsewhere: with state features phi(s) = one-hot(s)
it is the weight vector e_3.  gamma = 0.9.

Hand-derived answers (see each test) -- none uses the code under test:
* the large-margin classifier on one-hot states separates per state: with weight lam = 0.1 and M = 4
  samples each state's problem is min 1/4 max(0, 1 - 2c) + lam c^2 (w_sR = c = -w_sL), minimised at the
  kink c = 1/2 (the slope -1/2 + 2 lam c stays < 0 up to c = 1/(4 lam) = 2.5);
* CSI's reward targets r_i = q(s_i, R) - gamma max_a q(s_i + 1, a) = 0.5 - 0.9 * 0.5 = 0.05 for s = 0, 1, 2 and
  0.5 at the terminal step from 3; r_min = 0.05 - 1 = -0.95; least squares on one-hot features with one
  expert and one heuristic sample per state: omega_s = (r_s + r_min) / 2;
* SCIRL's feature expectations mu_t = sum_{j >= t} 0.9^(j - t) e_{s_j}; with all hinges active the
  minimiser of 1/M sum_i max(0, 1 - (1 - gamma) theta' mu_i) + lam/2 ||theta||^2 is
  theta = (1 - gamma) / (lam M) sum_i mu_i (then check (1 - gamma) theta' mu_i < 1 for every i).
"""
import math

import pytest
import torch

from irl.baselines import ActionBins, csi, large_margin, scirl, step_data
from irl.baselines.scirl import mc_feature_expectations
from irl.data import Demonstrations

G = 0.9
BINS = ActionBins(-1.0, 1.0, 2)


class OneHot(torch.nn.Module):
    n_features = 5

    def forward(self, x, u=None, x_next=None):
        return torch.nn.functional.one_hot(x[..., 0].round().long(), 5).to(torch.float64)


def chain_demos():
    s = torch.arange(4, dtype=torch.float64).view(1, 4, 1)
    u = torch.full((1, 4, 1), 0.5, dtype=torch.float64)
    return Demonstrations(s, u, s + 1)


def test_action_bins_labels_and_centres():
    b = ActionBins(-math.pi / 12, math.pi / 12, 10)
    w = math.pi / 60
    u = torch.tensor([-math.pi / 12, -math.pi / 12 + 0.999 * w, -math.pi / 12 + 1.001 * w, 0.0, math.pi / 12, 5.0, -5.0])
    assert b.label(u).tolist() == [0, 0, 1, 5, 9, 9, 0]
    assert torch.allclose(b.centers[[0, 9]], torch.tensor([-math.pi / 12 + w / 2, math.pi / 12 - w / 2], dtype=torch.float64))
    with pytest.raises(ValueError, match="n must be an int >= 2"):
        ActionBins(0.0, 1.0, 1)


def test_large_margin_two_actions_one_sample():
    # J(w) = max(w0, w1 + 1) - w0 + 0.5 ||w||^2 (lam = 1): with d = w0 - w1 and w0 = -w1 = d/2 it is
    # max(0, 1 - d) + d^2 / 4, minimised at d = 1: w = (0.5, -0.5), J = 0.25
    f = torch.ones(1, 1, dtype=torch.float64)
    onehot = lambda a: torch.nn.functional.one_hot(a, 2).to(torch.float64)  # noqa: E731
    w, j, hist = large_margin(lambda w: f @ w, lambda a: f.T @ (onehot(a) - onehot(torch.tensor([0]))),
                              torch.tensor([0]), (1, 2), lam=1.0, iterations=2000)
    assert j == pytest.approx(0.25, abs=2e-3)
    assert w[0].tolist() == pytest.approx([0.5, -0.5], abs=0.05)
    assert hist[0] == pytest.approx(1.0)             # at w = 0: max(0, 0 + 1) - 0


def test_step_data_flags_terminal_and_labels():
    d = step_data(chain_demos(), BINS, torch.tensor([True]))
    assert d.label.tolist() == [1, 1, 1, 1]
    assert d.terminal.tolist() == [False, False, False, True]
    assert d.t.tolist() == [0, 1, 2, 3]


def test_csi_chain_hand_checked():
    data = step_data(chain_demos(), BINS, torch.tensor([True]))
    res = csi(data, lambda x: OneHot()(x), OneHot(), BINS, G, lam=0.1, iterations=3000, ridge=1e-9)
    assert res.accuracy == 1.0
    assert res.w[:4, 1].tolist() == pytest.approx([0.5] * 4, abs=0.02)
    assert res.w[:4, 0].tolist() == pytest.approx([-0.5] * 4, abs=0.02)
    assert res.r_hat.tolist() == pytest.approx([0.05, 0.05, 0.05, 0.5], abs=0.03)
    r_min = float(res.r_hat.min()) - 1
    assert res.r_min == pytest.approx(r_min)
    # least squares on one-hot features: the mean of each state's two targets; unseen state 4 gets 0
    assert res.omega[:4].tolist() == pytest.approx(((res.r_hat + r_min) / 2).tolist(), abs=1e-6)
    assert abs(float(res.omega[4])) < 1e-6
    # the recovered reward ranks the state that enters the goal first, like the true reward e_3
    assert int(res.omega[:4].argmax()) == 3


def test_csi_without_heuristic_regresses_the_targets():
    data = step_data(chain_demos(), BINS, torch.tensor([True]))
    res = csi(data, lambda x: OneHot()(x), OneHot(), BINS, G, lam=0.1, iterations=3000, ridge=1e-9, heuristic=False)
    assert res.omega[:4].tolist() == pytest.approx(res.r_hat.tolist(), abs=1e-6)
    assert res.r_min is None


def _greedy_right(reward):
    # value iteration on the chain with state reward r(s) per step, terminal after leaving 3 to the right
    V = [0.0] * 5
    for _ in range(200):
        V = [max(reward[s] + G * (0.0 if s + 1 == 4 else V[s + 1]), reward[s] + G * V[max(s - 1, 0)])
             for s in range(4)] + [0.0]
    return all(reward[s] + G * (0.0 if s + 1 == 4 else V[s + 1]) >= reward[s] + G * V[max(s - 1, 0)] for s in range(4))


def test_mc_feature_expectations_two_trajectories():
    # trajectory A: states 0, 1, 2 (length 3), trajectory B: states 3, 4 (length 2), padded to T = 3
    s = torch.tensor([[0.0, 1.0, 2.0], [3.0, 4.0, 0.0]], dtype=torch.float64).unsqueeze(-1)
    mask = torch.tensor([[True, True, True], [True, True, False]])
    demos = Demonstrations(s, torch.zeros(2, 3, 1, dtype=torch.float64), s + 1, mask)
    data = step_data(demos, BINS)
    mu = mc_feature_expectations(OneHot()(data.x), data, G)
    e = torch.eye(5, dtype=torch.float64)
    expect = torch.stack([e[0] + G * e[1] + G * G * e[2], e[1] + G * e[2], e[2], e[3] + G * e[4], e[4]])
    assert torch.allclose(mu, expect)


def test_scirl_chain_hand_checked():
    data = step_data(chain_demos(), BINS, torch.tensor([True]))
    lam = 0.1
    res = scirl(data, OneHot(), BINS, G, lam=lam, iterations=200)
    sum_mu = torch.tensor([1.0, 1 + G, 1 + G + G ** 2, 1 + G + G ** 2 + G ** 3, 0.0], dtype=torch.float64)
    expect = (1 - G) / (lam * 4) * sum_mu                   # = [0.25, 0.475, 0.6775, 0.85975, 0]
    assert res.omega.tolist() == pytest.approx([0.25, 0.475, 0.6775, 0.85975, 0.0], abs=1e-9)
    assert torch.allclose(res.omega, expect)
    mu0 = torch.tensor([1.0, G, G ** 2, G ** 3, 0.0], dtype=torch.float64)
    assert (1 - G) * float(res.omega @ mu0) < 1             # every hinge active: the closed form holds
    assert int(res.omega.argmax()) == 3                      # the goal-entering state, as the true reward
    # ... but the reward is positive everywhere, so its optimal policy never terminates: from 3, bouncing
    # 3 -> 2 -> 3 is worth (r3 + gamma r2) / (1 - gamma^2) = (0.85975 + 0.9 * 0.6775) / 0.19 = 7.734 > r3 = 0.86
    # (the failure the thesis reports for SCIRL on the ship, §5.6.3)
    assert not _greedy_right(res.omega[:4].tolist())
    assert (0.85975 + G * 0.6775) / (1 - G * G) == pytest.approx(7.7342, abs=1e-4)
    # CSI's recovered reward also makes "right" optimal in the chain
    c = csi(data, lambda x: OneHot()(x), OneHot(), BINS, G, lam=0.1, iterations=3000)
    assert _greedy_right(c.omega[:4].tolist())


def test_scirl_rejects_bad_input():
    data = step_data(chain_demos(), BINS, torch.tensor([True]))
    with pytest.raises(ValueError, match="heuristic"):
        scirl(data, OneHot(), BINS, G, heuristic=False)
    with pytest.raises(ValueError, match="gamma"):
        scirl(data, OneHot(), BINS, 1.0)
