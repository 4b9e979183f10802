"""The ship IRL experiment (§5.6.3): the batched rollout against the TorchRL environment, feature
returns against irl.features, the demonstrations' replay-buffer round trip, the memory meter, config
errors, and a tiny-budget smoke run of ``+exp=irl_ship``."""
import math

import pytest
import torch

from irl.data import Demonstrations
from irl.experiments.ship import check_ship_config
from irl.experiments.ship_data import PeakRSS, expert_demonstrations, save_demonstrations
from irl.experiments.ship_rl import make_env, policy_features, reward_features, rollout
from irl.features import StateFeatures, feature_returns
from irl_helpers import run_train

TINY = ["+exp=irl_ship", "irl.counts=[4,6]", "irl.repetitions=1", "irl.horizon=40", "irl.expert.reinforce.iterations=2",
        "irl.imitator.iterations=2", "irl.classifiers.iterations=5", "irl.rbf_variant.methods=[some_irl]",
        "irl.expert.policy_rbf=[2,2,2,1]"]


def _theta(P, B, seed=0):
    return 0.05 * torch.randn(B, P, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def test_rollout_is_the_environment_step_by_step():
    env = make_env(60)
    pf = policy_features(env, [2, 2, 2, 1])
    th = _theta(pf.n_features, 3)
    out = rollout(env, th, pf, 60, 0.99, record=True)
    big = type(env)([3], preset="difficult", horizon=60)            # the TorchRL path, batch [3]
    td = big.reset()
    J = torch.zeros(3, dtype=torch.float64)
    alive = torch.ones(3, dtype=torch.bool)
    for t in range(60):
        x = td["observation"]
        assert torch.allclose(x[alive], out["observation"][alive, t]), t
        td["action"] = (pf(x) * th).sum(-1, keepdim=True)
        td = big.step(td)
        J += torch.where(alive, 0.99 ** t * td["next", "reward"][:, 0], 0.0)
        alive &= ~td["next", "done"][:, 0]
        td = td["next"].exclude("reward")
        if not alive.any():
            break
    assert torch.allclose(J, out["J"])


def test_exploring_rollout_rows_are_independent():
    # episode b's noise is row b of one [B, horizon] draw: changing (or shortening) another row's episode,
    # or appending rows, leaves it unchanged -- so one recovered reward's imitator cannot move another's
    env = make_env(80)
    pf = policy_features(env, [2, 2, 2, 1])
    th = _theta(pf.n_features, 3)
    run = lambda t: rollout(env, t, pf, 80, 0.99, std=0.05, generator=torch.Generator().manual_seed(7))  # noqa: E731
    a = run(th)
    th2 = th.clone()
    th2[0] = 5.0                                                  # row 0 now leaves the field at once
    b = run(th2)
    c = run(torch.cat([th, th[:1]]))                              # one row appended
    assert int(b["length"][0]) < int(a["length"][0])
    for k in ("J", "length"):
        assert torch.equal(a[k][1:], b[k][1:]) and torch.equal(a[k], c[k][:3])


def test_streamed_feature_returns_match_irl_features():
    env = make_env(80)
    pf, rf = policy_features(env, [2, 2, 2, 1]), reward_features(env, "tiles")
    demos, term, Phi = expert_demonstrations(env, _theta(pf.n_features, 5, 1), pf, 80, 0.99, rf)
    assert torch.allclose(Phi, feature_returns(demos, StateFeatures(rf), 0.99))
    # one tile per step: the discounted tile returns add up to sum_t gamma^t over each trajectory
    L = demos.lengths.double()
    assert torch.allclose(Phi.sum(-1), (1 - 0.99 ** L) / (1 - 0.99))
    rbf = reward_features(env, "rbf")
    _, _, Phi2 = expert_demonstrations(env, _theta(pf.n_features, 5, 1), pf, 80, 0.99, rbf)
    assert torch.allclose(Phi2, feature_returns(demos, StateFeatures(rbf), 0.99))


def test_demonstrations_round_trip_through_the_buffer(tmp_path):
    env = make_env(50)
    pf = policy_features(env, [2, 2, 2, 1])
    demos, term, _ = expert_demonstrations(env, _theta(pf.n_features, 4, 2) * 20, pf, 50, 0.99)
    path = save_demonstrations(tmp_path / "transitions", demos, term)
    back = Demonstrations.from_buffer(path)
    assert back.n_trajectories == 4 and back.n_dropped == 0
    assert torch.equal(back.lengths, demos.lengths)
    for a, b in ((back.observation, demos.observation), (back.action, demos.action),
                 (back.next_observation, demos.next_observation)):
        assert torch.allclose(a[back.mask], b[demos.mask])
    assert float(back.action.abs().max()) <= math.pi / 12 + 1e-12       # applied (clipped) actions


def test_peak_rss_sees_a_large_tensor():
    # in a fresh process (in a long pytest session the resident set holds whatever earlier tests left)
    import subprocess
    import sys
    from pathlib import Path

    code = ("import torch\nfrom irl.experiments.ship_data import PeakRSS, fix_malloc_threshold\n"
            "fix_malloc_threshold()\nwith PeakRSS() as m:\n    x = torch.ones(50 * 2 ** 20 // 8, dtype=torch.float64)\n"
            "    x += 1\n    del x\nprint(m.peak_bytes)\n")
    root = Path(__file__).resolve().parents[3]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    peak = out.stdout.strip().splitlines()[-1]
    if peak == "None":
        pytest.skip("no /proc/self/clear_refs here")
    assert int(peak) >= 45 * 2 ** 20                                   # the 50 MiB tensor


@pytest.mark.parametrize("key,value,match", [
    ("counts", [1], "irl.counts"), ("methods", ["csi", "girl"], "irl.methods"),
    ("gamma", 1.0, "irl.gamma"), ("classifiers.bins", 1, "irl.classifiers.bins"),
])
def test_config_errors_name_the_key(key, value, match):
    from omegaconf import OmegaConf

    c = OmegaConf.to_container(OmegaConf.load("conf/irl/ship.yaml"))
    node = c
    *parents, leaf = key.split(".")
    for p in parents:
        node = node[p]
    node[leaf] = value
    with pytest.raises(ValueError, match=match.replace(".", r"\.")):
        check_ship_config(c)


@pytest.mark.slow
def test_smoke_tiny_budget(tmp_path):
    s = run_train(TINY, tmp_path)
    res = s["results"]
    assert s["experiment"] == "ship" and s["counts"] == [4, 6]
    for m in ("some_irl", "some_irl_hessian", "some_irl_curvature", "csi", "scirl"):
        assert set(res["feature_error"][m]) == {"4", "6"}
        assert res["method_time_s"][m]["6"]["mean_s"] > 0
    # the error of theta_R is a distance between feature expectations: each is at most sum_t gamma^t
    assert 0 <= res["theta_R_feature_error"]["6"]["mean"] <= 2 * (1 - 0.99 ** 40) / 0.01
    for f in ("ship_feature_error.png", "ship_cost.png", "ship_trajectories_tiles.png", "ship_trajectories_rbf.png"):
        assert (tmp_path / f).is_file()
    back = Demonstrations.from_buffer(tmp_path / "transitions")
    assert back.n_trajectories == 6


def test_excitation_keeps_the_parameters_the_states_reach():
    from hcgl_torchrl.features import GaussianRBF

    from irl.experiments.ship import _excited

    # centres at x = 0 and x = 10 with scale 1: states at x in {0, 0.5} give energies
    # sum exp(-2 x^2) = 1 + e^-0.5 = 1.61 and sum exp(-2 (x - 10)^2) = e^-200 + e^-180.5 ~ 0
    f = GaussianRBF(torch.tensor([[0.0], [10.0]]), 1.0)
    x = torch.tensor([[[0.0], [0.5]]], dtype=torch.float64)
    d = Demonstrations(x, torch.zeros(1, 2, 1, dtype=torch.float64), x)
    assert _excited(d, f, 1e-3).tolist() == [True, False]
    assert _excited(d, f, 0.0).tolist() == [True, True]
