"""LinearRewardBlock: its output is phi(s, a)' omega on hand-computed features, batched over [R, E],
through a compiled graph (a control block's induced rewards) and from a reward.json; each error."""
import json
import math

import pytest
import torch
from torch import nn

from envs import LQREnv
from hcgl_torchrl import ACTION, STATE, ControlBlock, ControlGraph
from hcgl_torchrl.blocks import LinearRewardBlock
from hcgl_torchrl.features import GaussianRBF, PolynomialBasis
from irl import StateFeatures


class Keep:
    def __init__(self):
        self.seen = []

    def observe(self, data):
        self.seen.append(data.transitions)


def _poly():
    return PolynomialBasis.generate(2, in_dim=1)            # [1, x, x^2]


def test_polynomial_features_on_hand_values_batched():
    b = LinearRewardBlock(_poly(), [1.0, 2.0, 3.0])
    x = torch.tensor([2.0, 3.0, -1.0, 0.5, 0.0, 10.0], dtype=torch.float64).reshape(2, 3, 1)  # [R=2, E=3, 1]
    hand = torch.tensor([1 + 2 * v + 3 * v * v for v in (2.0, 3.0, -1.0, 0.5, 0.0, 10.0)]).reshape(2, 3, 1)
    assert torch.allclose(b.fn(x), hand.to(torch.float64), atol=1e-12)


def test_rbf_features_on_hand_values_and_state_features_unwrapped():
    rbf = GaussianRBF([[0.0], [1.0]], [[0.5], [2.0]], dims=[0], in_dim=2)    # exp(-x^2/0.5), exp(-(x-1)^2/2)
    w = [0.25, 0.75]
    hand = lambda x: 0.25 * math.exp(-x * x / 0.5) + 0.75 * math.exp(-(x - 1) ** 2 / 2)  # noqa: E731
    s = torch.tensor([[[0.0, 7.0]], [[1.0, -3.0]], [[-0.5, 0.0]]], dtype=torch.float64)   # [3, 1, 2]
    for feats in (rbf, StateFeatures(rbf, on="next")):
        out = LinearRewardBlock(feats, w).fn(s)
        assert out.shape == (3, 1, 1)
        assert out.flatten().tolist() == pytest.approx([hand(0.0), hand(1.0), hand(-0.5)], abs=1e-12)


def test_per_run_weights_and_action_features():
    b = LinearRewardBlock(_poly(), [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])        # run 0: 1, run 1: x^2
    x = torch.tensor([[[2.0], [3.0]], [[2.0], [3.0]]], dtype=torch.float64)    # [R=2, E=2, 1]
    assert b.fn(x).flatten().tolist() == [1.0, 1.0, 4.0, 9.0]

    class Quadratic(nn.Module):                        # phi(x, u, x') = [x^2, u^2] (the LQR's cost terms)
        n_features = 2

        def forward(self, x, u, x_next):
            return torch.cat([x * x, u * u], -1)

    b = LinearRewardBlock(Quadratic(), [0.3, 0.7], action_dim=1)
    sa = torch.tensor([[[2.0, 1.0], [-1.0, 3.0]]], dtype=torch.float64)        # [s, a]
    assert b.fn(sa).flatten().tolist() == pytest.approx([0.3 * 4 + 0.7 * 1, 0.3 * 1 + 0.7 * 9], abs=1e-12)


def _graph(reward_block):
    keep = Keep()
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: torch.ones_like(x), learner=keep))      # u = 1: x_t = t
    g.add("R", reward_block)
    g.data(STATE, "C").data("C", ACTION).data(STATE, "R").reward("R", "C")
    return g, keep


def test_in_a_graph_a_control_block_is_paid_phi_omega_of_its_next_state():
    env = LQREnv([2, 1], dim=1, x0=0.0)
    g, keep = _graph(LinearRewardBlock(_poly(), [[1.0, 2.0, 3.0], [0.0, 0.0, 1.0]]))
    policy = g.compile(env=env)
    td = policy.wrap_env(env).rollout(5, policy)
    policy.learn(td)
    tr = keep.seen[0]
    run0, run1 = tr["run"] == 0, tr["run"] == 1
    # the reward of the transition from x_t = t is read at the next decision, x = t + 1
    assert tr["reward"][run0].flatten().tolist() == [1 + 2 * x + 3 * x * x for x in (1.0, 2.0, 3.0, 4.0)]
    assert tr["reward"][run1].flatten().tolist() == [1.0, 4.0, 9.0, 16.0]


def test_per_run_weights_reach_the_terminal_cycle_of_a_done_step():
    env = LQREnv([2, 1], dim=1, x0=0.0, horizon=3)      # episodes end after 3 steps: x_3 = 3 is terminal
    g, keep = _graph(LinearRewardBlock(_poly(), [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    policy = g.compile(env=env)
    td = policy.wrap_env(env).rollout(3, policy, break_when_any_done=False)
    policy.learn(td)
    tr = keep.seen[0]
    assert tr["reward"][tr["run"] == 1].flatten().tolist() == [1.0, 4.0, 9.0]   # the last one: x_3^2 = 9
    assert tr["reward"][tr["run"] == 0].flatten().tolist() == [1.0, 1.0, 1.0]


def test_from_reward_json_with_a_features_yaml(tmp_path):
    (tmp_path / "reward.json").write_text(json.dumps({"n_features": 3, "reward": {"omega": [1.0, 2.0, 3.0]}}))
    (tmp_path / "f.yaml").write_text("_target_: hcgl_torchrl.features.PolynomialBasis.generate\nmax_degree: 2\n"
                                     "in_dim: 1\n")
    b = LinearRewardBlock.from_reward_json(tmp_path / "reward.json", features=tmp_path / "f.yaml")
    assert b.fn(torch.tensor([[[2.0]]], dtype=torch.float64)).item() == 17.0
    b = LinearRewardBlock.from_reward_json(tmp_path / "reward.json", features=_poly())
    assert b.omega.tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize("content, match", [
    (None, "no file .*reward.json; give the reward.json that python -m irl.cli"),
    ("{not json", "not a JSON file"),
    (json.dumps({"method": "some_irl"}), r"no reward weights \(expected the key reward.omega"),
    (json.dumps({"reward": {"omega": "abc"}}), "reward.omega is not a list of numbers"),
    (json.dumps({"reward": {"omega": [0.5, 0.5]}}), r"reward.omega has 2 weights, but the features .* give 3; pass"),
    (json.dumps({"n_features": 4, "reward": {"omega": [0.2, 0.3, 0.5]}}), r"\(n_features 4\)"),
])
def test_reward_json_errors_name_the_file_and_the_fix(tmp_path, content, match):
    p = tmp_path / "reward.json"
    if content is not None:
        p.write_text(content)
    with pytest.raises((ValueError, FileNotFoundError), match=match) as err:
        LinearRewardBlock.from_reward_json(p, features=_poly())
    assert "\n" not in str(err.value) and str(p) in str(err.value)


def test_constructor_errors():
    with pytest.raises(ValueError, match=r"omega has shape \[2\], but the features PolynomialBasis give 3"):
        LinearRewardBlock(_poly(), [0.5, 0.5])
    with pytest.raises(ValueError, match="omega is NaN or infinite"):
        LinearRewardBlock(_poly(), [0.5, float("nan"), 0.5])
    with pytest.raises(ValueError, match="no positive integer n_features"):
        LinearRewardBlock(nn.Identity(), [1.0])
    with pytest.raises(ValueError, match="action_dim must be an int >= 0"):
        LinearRewardBlock(_poly(), [1.0, 0.0, 0.0], action_dim=-1)
    with pytest.raises(FileNotFoundError, match="no file nowhere.yaml; give the YAML file"):
        LinearRewardBlock("nowhere.yaml", [1.0])
    b = LinearRewardBlock(_poly(), [[1.0, 0.0, 0.0]] * 3)
    with pytest.raises(ValueError, match=r"omega holds 3 runs' weights, the batch has 2 runs"):
        b.fn(torch.zeros(2, 1, 1, dtype=torch.float64))
