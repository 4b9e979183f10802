"""The ship IRL experiment (§5.6.3): the deterministic evaluation against a hand trace of the straight
run (length, return, tile-feature returns), the per-run tile reward, the demonstrations' replay-buffer
round trip, the memory meter, config errors, and a tiny-budget smoke run of ``+exp=irl_ship``."""
import math

import pytest
import torch

from irl.data import Demonstrations
from irl.experiments.ship import check_ship_config
from hcgl_torchrl.learners import LinearReward
from irl.experiments.ship_data import PeakRSS, expert_demonstrations, save_demonstrations
from irl.experiments.ship_rl import evaluate, linear_reward, make_env, policy_features, reward_features
from irl_helpers import run_train

TINY = ["+exp=irl_ship", "irl.counts=[4,6]", "irl.repetitions=1", "irl.horizon=40", "irl.expert.reinforce.iterations=2",
        "irl.imitator.iterations=2", "irl.classifiers.iterations=5", "irl.rbf_variant.methods=[some_irl]",
        "irl.expert.policy_rbf=[2,2,2,1]"]


def _theta(P, B, seed=0):
    return 0.05 * torch.randn(B, P, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def _straight_run(horizon, gamma=0.99):
    """Hand trace of ``theta = 0`` (``u = 0``) from the fixed start ``(0, 0, pi/2, 0)``: the ship moves
    along ``y = 0`` by ``v dt sin(pi/2)`` per step, never meets the gate, and leaves the field once
    ``x > 150`` (reward -10000 on that step, -1 before).  Returns the visited ``x`` before each step, the
    length and the discounted return."""
    x, xs = 0.0, []
    while len(xs) < horizon:
        xs.append(x)
        x += 3.0 * 0.2 * math.sin(math.pi / 2)
        if x > 150.0:
            break
    L = len(xs)
    left = x > 150.0
    J = -sum(gamma ** t for t in range(L - 1)) + (-10000.0 if left else -1.0) * gamma ** (L - 1)
    return xs, L, J, left


def test_evaluate_straight_run_closed_form():
    env = make_env((1, 1), 300)
    pf, rf = policy_features(env, [2, 2, 2, 1]), reward_features(env, "tiles")
    xs, L, J, left = _straight_run(300)
    assert left and 200 < L < 300
    out = evaluate(torch.zeros(1, pf.n_features, dtype=torch.float64), pf, 300, 0.99, rf)
    assert int(out["length"][0]) == L and bool(out["terminated"][0]) and not bool(out["gate"][0])
    assert abs(float(out["J"][0]) - J) < 1e-9 * abs(J)
    # one 7.5 m tile per step along y = 0: tile (floor(x / 7.5), 0), flat index 20 * ix (clamped at 19)
    Phi = torch.zeros(400, dtype=torch.float64)
    for t, x in enumerate(xs):
        Phi[20 * min(int(x // 7.5), 19)] += 0.99 ** t
    assert torch.allclose(out["Phi"][0], Phi)
    demos = out["demos"]
    assert demos.n_trajectories == 1 and int(demos.lengths[0]) == L
    assert torch.allclose(demos.observation[0, :L, 0], torch.tensor(xs, dtype=torch.float64))
    # cut by a shorter horizon: truncated, not terminated, J = -sum_t gamma^t
    short = evaluate(torch.zeros(2, pf.n_features, dtype=torch.float64), pf, 40, 0.99)
    assert short["length"].tolist() == [40, 40] and not bool(short["terminated"].any())
    assert torch.allclose(short["J"], torch.full((2,), -(1 - 0.99 ** 40) / 0.01, dtype=torch.float64))


def test_linear_reward_reads_tiles_through_their_index():
    env = make_env((1, 1), 10)
    rf = reward_features(env, "tiles")
    omega = torch.rand(3, 400, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    x = 150 * torch.rand(3, 5, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    fast = linear_reward(rf, omega)
    assert fast.index                                         # the gather path
    expected = (rf(x) * omega.unsqueeze(1)).sum(-1, keepdim=True)
    assert torch.allclose(fast(x, None, None), expected)
    assert torch.allclose(LinearReward(rf, omega)(x, None, None), expected)


def test_demonstrations_round_trip_through_the_buffer(tmp_path):
    env = make_env((1, 1), 50)
    pf = policy_features(env, [2, 2, 2, 1])
    demos, term, _ = expert_demonstrations(_theta(pf.n_features, 4, 2) * 20, pf, 50, 0.99)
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
    ("constraints.hessian.max_iter", 0, "irl.constraints.hessian.max_iter"),
    ("constraints.hessian.tol", -1.0, "irl.constraints.hessian.tol"),
    ("constraints.curvature.max_iter", 2.5, "irl.constraints.curvature.max_iter"),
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
        t = res["method_time_s"][m]["6"]
        assert len(t["per_set_s"]) == 1 and t["max_s"] == max(t["per_set_s"])
    # each SOME-IRL constraint says how it was met (or why not): the outcome, then the solver's own status
    for st in res["status"]["some_irl_curvature"]["6"]:
        assert st.split(";")[0].split(" ")[0] in ("ok", "relaxed", "failed")
        assert st.startswith("failed") or any(f"; {k}" in st for k in ("unconstrained", "slsqp", "segment"))
    for st in res["status"]["some_irl_hessian"]["6"]:
        assert st.startswith("failed") or any(f"; {k}" in st for k in ("unconstrained", "cuts"))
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
