"""+exp=irl_to_hcgl's plumbing on a tiny budget: the experts' C_L episodes saved and read back, SOME-IRL's
weights against a second, hand-written implementation (closed form on a 2-feature simplex), the
recovered-reward agent's R_L against phi' omega of C_L's input on rolled-out steps, and the config checks."""
import json
import math

import pytest
import torch

from hcgl_torchrl import keys as K
from hcgl_torchrl.config import ConfigError
from hcgl_torchrl.io.transitions import write_transitions
from irl import Demonstrations
from irl.experiments import check_irl_config
from hcgl_torchrl.experiments.irl_to_hcgl import (ToHCGLSettings, features_yaml, heading_features, record_demonstrations,
                                     recover_rewards, recovered_agent)

WIDTHS = [0.5, 2.0]
S = ToHCGLSettings(expert_means=[0.2, 0.6], expert_std=0.1, demo_envs=2, demo_steps=200, widths=WIDTHS)


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    flat = record_demonstrations(S, 2, seed=2)
    folder = write_transitions(tmp_path_factory.mktemp("demos") / "transitions", flat)
    return flat, Demonstrations.from_buffer(folder)


def test_saved_episodes_are_c_l_episodes_of_the_experts(demos):
    flat, d = demos
    assert d.obs_dim == 2 and d.action_dim == 1 and d.n_trajectories >= 8
    assert int(d.lengths.max()) <= 100                       # C_L's horizon
    # u = |k| e at every step: the noiseless expert's gain is each step's u / e
    e, u = d.observation[..., 0], d.action[..., 0]
    k = (u * e).sum(-1) / (e * e).sum(-1)
    assert torch.allclose(u[d.mask], (k.unsqueeze(-1) * e)[d.mask], atol=1e-12)
    assert set(flat["expert"].flatten().tolist()) == {0, 1} and set(d.extra["run"].tolist()) == {0, 1}


def _hand_some_irl(d, run):
    """SOME-IRL (plain, optimal baseline) written out: theta_i = sum u e / sum e^2, Phi_ik = sum_t
    0.99^t exp(-e'^2 / (2 w_k^2)), s_i = (theta_i - mean) / var, b_k = sum s^2 Phi_k / sum s^2,
    M_k = mean s (Phi_k - b_k); on the simplex of 2 features min (M' w)^2 is M' w = 0 when the M_k
    differ in sign, else the vertex of the smaller |M_k|."""
    sel = d.extra["run"] == run
    e, u, e2, m = d.observation[sel, :, 0], d.action[sel, :, 0], d.next_observation[sel, :, 0], d.mask[sel]
    theta = (u * e * m).sum(-1) / (e * e * m).sum(-1)
    disc = 0.99 ** torch.arange(e.shape[1], dtype=torch.float64)
    Phi = torch.stack([(torch.exp(-e2 ** 2 / (2 * w * w)) * m * disc).sum(-1) for w in WIDTHS], -1)
    mean, var = theta.mean(), ((theta - theta.mean()) ** 2).mean()
    s = (theta - mean) / var
    b = (s * s) @ Phi / (s * s).sum()
    M = (s.unsqueeze(-1) * (Phi - b)).mean(0)
    if M[0] * M[1] < 0:
        w0 = float(M[1] / (M[1] - M[0]))
        return [w0, 1 - w0]
    return [1.0, 0.0] if abs(M[0]) < abs(M[1]) else [0.0, 1.0]


def test_recovered_weights_equal_a_hand_written_some_irl(demos):
    _, d = demos
    res = recover_rewards(d, heading_features(WIDTHS), S, 2)
    hand = [_hand_some_irl(d, r) for r in range(2)]
    assert 0.1 < hand[1][0] < 0.9                 # this data set's weights are a root of M' w, not a vertex
    for r in res:
        assert r["n_features"] == 2 and r["method"] == "some_irl"
        # to the QP solver's tolerance (Clarabel's defaults, 1e-8; the root is a strict minimum of (M' w)^2)
        assert r["reward"]["omega"] == pytest.approx(hand[r["run"]], abs=1e-6)


def test_recovered_agent_pays_c_l_phi_omega_of_its_input(tmp_path):
    from envs import ShipSteeringEnv

    omega = [[0.3, 0.7], [1.0, 0.0]]
    (tmp_path / "reward.json").write_text(json.dumps({"n_features": 2, "reward": {"omega": omega}}))
    (tmp_path / "features.yaml").write_text(features_yaml(WIDTHS))
    g = recovered_agent(2, 0, reward=str(tmp_path / "reward.json"), features=str(tmp_path / "features.yaml"),
                        low={"mu": 0.5})
    env = ShipSteeringEnv([2, 1], preset="small", seed=0)
    policy = g.compile(env=env)
    assert policy.block("C_L").reward_key == K.out_key("R_L")
    td = policy.wrap_env(env).rollout(4, policy)
    e = td["hcgl", "C_L", "in"][..., 0]                                     # [R, E, T]
    hand = torch.stack([sum(w * torch.exp(-e[r] ** 2 / (2 * s * s)) for w, s in zip(omega[r], WIDTHS))
                        for r in range(2)])
    assert torch.allclose(td["hcgl", "R_L", "out"][..., 0], hand, atol=1e-12)
    # and C_L's input is the heading error of the ship towards C_H's set-point (Appendix A.3: atan2(dx, dy))
    x, sp = td["observation"], td["hcgl", "C_H", "out"]
    err = torch.atan2(sp[..., 0] - x[..., 0], sp[..., 1] - x[..., 1]) - x[..., 2]
    assert torch.allclose(torch.remainder(err + math.pi, 2 * math.pi) - math.pi, e, atol=1e-9)


def test_reward_rows_must_match_the_runs(tmp_path):
    (tmp_path / "reward.json").write_text(json.dumps({"reward": {"omega": [[0.5, 0.5]] * 3}}))
    (tmp_path / "features.yaml").write_text(features_yaml(WIDTHS))
    with pytest.raises(ValueError, match=r"holds 3 runs' weights, the agent has runs=2"):
        recovered_agent(2, 0, reward=str(tmp_path / "reward.json"), features=str(tmp_path / "features.yaml"))


@pytest.mark.parametrize("bad, key", [({"bogus": 1}, "irl.bogus"), ({"expert_std": 0.0}, "irl.expert_std"),
                                      ({"method": "girl"}, "irl.method"), ({"widths": []}, "irl.widths")])
def test_config_errors_name_the_key(bad, key):
    with pytest.raises(ConfigError) as err:
        check_irl_config({"experiment": "to_hcgl", **bad})
    assert err.value.key == key and "\n" not in str(err.value)


def test_feature_yaml_files_build_the_features_they_name(tmp_path):
    from hcgl_torchrl.blocks.reward import load_features
    from hcgl_torchrl.experiments.irl_to_hcgl import POLICY_FEATURES_YAML

    x = torch.tensor([[0.3, 5.0], [-1.2, 0.1], [2.5, 40.0]], dtype=torch.float64)      # [e, distance]
    (tmp_path / "f.yaml").write_text(features_yaml(WIDTHS))
    (tmp_path / "p.yaml").write_text(POLICY_FEATURES_YAML)
    phi = load_features(tmp_path / "f.yaml")(x, None, x)                                 # on the next state
    hand = torch.stack([torch.exp(-x[:, 0] ** 2 / (2 * w * w)) for w in WIDTHS], -1)
    assert torch.allclose(phi, hand, atol=1e-12)
    assert torch.equal(load_features(tmp_path / "p.yaml")(x), x[:, :1])
