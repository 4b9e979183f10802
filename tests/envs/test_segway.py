"""Tests of the Segway environment (thesis Appendix A.4).

Expected values come from an independent numpy transcription of the thesis equations (with the
denominator typo fixed), integrated by scipy's adaptive DOP853 at rtol 1e-10, or are written out by
hand; none of them uses the code under test.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs, step_mdp

from envs.segway import TABLEAUS, SegwayEnv, SegwayParams

# Table A.3
M_R, M_P, I_P, I_R, L, R, G = 0.3 * 2, 2.55, 2.6e-2, 4.54e-4 * 2, 13.8e-2, 5.5e-2, 9.81
QDIAG = np.array([10.0, 3.0, 0.1, 0.1])


def thesis_rhs(t, x, u):
    """Thesis A.4, state [s, alpha, omega_alpha, omega_beta]; both denominators h1 h3 - h2^2."""
    s, alpha, wa, wb = x
    h1 = (M_R + M_P) * R ** 2 + I_R
    h2 = M_P * R * L * np.cos(alpha)
    h3 = L ** 2 * M_P + I_P
    d_wa = -(h2 * L * M_P * R * wa ** 2 * np.sin(alpha) - G * h1 * L * M_P * np.sin(alpha)
             + (h2 + h1) * u) / (h1 * h3 - h2 ** 2)
    d_wb = (h3 * L * M_P * R * wa ** 2 * np.sin(alpha) - G * h2 * L * M_P * np.sin(alpha)
            + (h3 + h2) * u) / (h1 * h3 - h2 ** 2)
    return [-wb * R, wa, d_wa, d_wb]


def reference_trajectory(x0, torques, dt):
    """States after each control period, torque clipped to [-5, 5] and held over the period."""
    xs, x = [], np.asarray(x0, dtype=float)
    for u in torques:
        u = float(np.clip(u, -5.0, 5.0))
        sol = solve_ivp(thesis_rhs, (0.0, dt), x, args=(u,), method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        xs.append(x)
    return np.stack(xs)


START_STATES = np.array([
    [-1.0, math.pi / 8, 0.0, 0.0],      # thesis start
    [0.5, -0.3, 1.0, -3.0],
    [0.0, 0.05, -2.0, 5.0],
    [1.2, 0.6, 0.5, 10.0],
])
# one sequence per start state, including an out-of-box torque (clipped to 5)
TORQUES = np.array([
    [5.0, -5.0, 0.0, 2.5, -3.0, 1.0, 4.0, -4.0, 0.5, -1.0, 3.0, -2.0],
    [-2.0, -2.0, 1.0, 3.0, 3.0, -0.5, -4.5, 2.0, 0.0, 1.5, -1.0, 0.25],
    [0.0, 1.0, -1.0, 2.0, -2.0, 3.0, -3.0, 4.0, -4.0, 5.0, -5.0, 0.0],
    [7.0, 5.0, 3.0, 1.0, -1.0, -3.0, -5.0, -5.0, -2.0, 0.0, 2.0, 4.0],
])


def run_torques(env, x0, torques):
    """Step ``env`` from ``x0`` through the torque columns; returns observations [T, *B, 4] and the
    last step's output tensordict."""
    td = TensorDict({"observation": torch.as_tensor(x0, dtype=env.dtype_),
                     "t": torch.zeros((*env.batch_size, 1), dtype=torch.int64)}, batch_size=env.batch_size)
    obs = []
    for k in range(torques.shape[-1]):
        td["action"] = torch.as_tensor(torques[..., k:k + 1], dtype=env.dtype_)
        out = env._step(td)
        obs.append(out["observation"])
        td = TensorDict({"observation": out["observation"], "t": out["t"]}, batch_size=env.batch_size)
    return torch.stack(obs), out


# ---------------------------------------------------------------------------------------- specs
@pytest.mark.parametrize("shape", [[1], [64], [3, 5]])
def test_check_env_specs(shape):
    env = SegwayEnv(shape, seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].shape == (*shape, 4)
    assert env.action_spec.shape == (*shape, 1)
    assert torch.all(env.action_spec.space.low == -5) and torch.all(env.action_spec.space.high == 5)


def test_defaults_match_thesis():
    p = SegwayParams()
    assert (p.M_r, p.M_p, p.I_p, p.I_r, p.l, p.r, p.g) == (0.6, 2.55, 2.6e-2, 9.08e-4, 0.138, 0.055, 9.81)
    assert p.u_max == 5 and p.dt == 0.02 and p.Q == (10.0, 3.0, 0.1, 0.1) and p.fall_reward == -10000
    assert p.alpha_max == math.pi / 2 and p.s_max == 2 and p.horizon == 1500 and p.gamma == 0.99
    assert p.substeps == 2 and SegwayParams(dt=0.01).substeps == 1
    assert SegwayParams(integrator="rk4").substeps == 16 and SegwayParams(n_substeps=5).substeps == 5
    env = SegwayEnv([2], seed=0)
    assert env.horizon == 1500 and env.gamma == 0.99
    torch.testing.assert_close(env.reset()["observation"],
                               torch.tensor([[-1.0, math.pi / 8, 0.0, 0.0]] * 2), rtol=0, atol=0)


# ---------------------------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("kw", [{}, {"dt": 0.01}, {"integrator": "rk4"}],
                         ids=["dop853-0.02", "dop853-0.01", "rk4-0.02"])
def test_trajectories_match_solve_ivp(kw):
    env = SegwayEnv([4], dtype=torch.float64, seed=0, **kw)
    dt = env.params.dt
    obs, _ = run_torques(env, START_STATES, TORQUES)
    ref = np.stack([reference_trajectory(x0, u, dt) for x0, u in zip(START_STATES, TORQUES)], axis=1)
    np.testing.assert_allclose(obs.numpy(), ref, rtol=0, atol=1e-6)


def test_float32_close_to_reference():
    env = SegwayEnv([4], dtype=torch.float32, seed=0)
    obs, _ = run_torques(env, START_STATES, TORQUES)
    ref = np.stack([reference_trajectory(x0, u, 0.02) for x0, u in zip(START_STATES, TORQUES)], axis=1)
    assert obs.dtype == torch.float32
    np.testing.assert_allclose(obs.double().numpy(), ref, rtol=1e-5, atol=1e-4)


def test_batch_shape_2d_matches_flat():
    x0 = np.concatenate([START_STATES, START_STATES[::-1], START_STATES[:2] * 0.5])[:10]
    u = np.concatenate([TORQUES, TORQUES[::-1], TORQUES[:2]])[:10, :5]
    flat, _ = run_torques(SegwayEnv([10], dtype=torch.float64, seed=0), x0, u)
    grid, out = run_torques(SegwayEnv([2, 5], dtype=torch.float64, seed=0), x0.reshape(2, 5, 4),
                            u.reshape(2, 5, -1))
    assert grid.shape == (5, 2, 5, 4) and out["reward"].shape == (2, 5, 1)
    torch.testing.assert_close(grid.reshape(5, 10, 4), flat, rtol=0, atol=1e-14)


def test_torque_is_clipped():
    env = SegwayEnv([1], dtype=torch.float64, seed=0)
    x0 = np.array([[0.0, 0.1, 0.0, 0.0]])
    big, _ = run_torques(env, x0, np.array([[7.0, -12.0]]))
    lim, _ = run_torques(env, x0, np.array([[5.0, -5.0]]))
    torch.testing.assert_close(big, lim, rtol=0, atol=0)


def test_tableaus_consistent():
    for name, (rows, b) in TABLEAUS.items():
        assert len(rows) == len(b) and abs(sum(b) - 1) < 1e-14, name
        assert all(len(row) == i for i, row in enumerate(rows)), name
    try:
        from scipy.integrate._ivp import dop853_coefficients as d8  # private module; optional check
    except ImportError:  # pragma: no cover
        pytest.skip("scipy's DOP853 table not importable")
    rows, b = TABLEAUS["dop853"]
    A = np.zeros((12, 12))
    for i, row in enumerate(rows):
        A[i, :i] = row
    np.testing.assert_allclose(A, d8.A[:12, :12], rtol=0, atol=1e-15)
    np.testing.assert_allclose(b, d8.B, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------------- reward / absorbing
def test_fall_is_absorbing():
    env = SegwayEnv([1], dtype=torch.float64, seed=0)
    x0 = np.array([[0.0, 1.4, 0.0, 0.0]])
    ref = reference_trajectory(x0[0], np.zeros(10), 0.02)
    k_fall = int(np.argmax(np.abs(ref[:, 1]) > math.pi / 2))
    assert k_fall > 0 and abs(ref[k_fall - 1, 1]) <= math.pi / 2  # falls within 10 steps, not at once
    td = env.reset()
    td["observation"] = torch.tensor(x0)
    for k in range(k_fall + 1):
        td["action"] = torch.zeros(1, 1, dtype=torch.float64)
        td = env.step(td)
        nxt = td["next"]
        if k < k_fall:
            assert not nxt["terminated"].item() and not nxt["done"].item()
            x = ref[k]
            assert nxt["reward"].item() == pytest.approx(-(QDIAG * x * x).sum(), rel=1e-7)
        td = step_mdp(td)
    assert abs(nxt["observation"][0, 1].item()) > math.pi / 2
    assert nxt["reward"].item() == -10000.0
    assert nxt["terminated"].item() and nxt["done"].item() and not nxt["truncated"].item()


def test_out_of_track_is_absorbing():
    # Upright at rest with no torque stays upright; the wheel rolls at d_beta = -10 -> ds = +0.55 m/s.
    env = SegwayEnv([2], dtype=torch.float64, seed=0)
    td = TensorDict({"observation": torch.tensor([[1.99, 0.0, 0.0, -10.0], [-1.99, 0.0, 0.0, -10.0]],
                                                 dtype=torch.float64),
                     "t": torch.zeros(2, 1, dtype=torch.int64),
                     "action": torch.zeros(2, 1, dtype=torch.float64)}, batch_size=[2])
    out = env._step(td)
    torch.testing.assert_close(out["observation"][:, 0], torch.tensor([2.001, -1.979], dtype=torch.float64))
    assert out["terminated"][:, 0].tolist() == [True, False]
    assert out["truncated"][:, 0].tolist() == [False, False]
    assert out["reward"][0, 0].item() == -10000.0
    # second env: next state [-1.979, 0, 0, -10], reward -(10 * 1.979^2 + 0.1 * 100)
    assert out["reward"][1, 0].item() == pytest.approx(-(10 * 1.979 ** 2 + 0.1 * 100), rel=1e-12)


def test_reward_on_known_state():
    env = SegwayEnv([1], dtype=torch.float64, seed=0)
    x = torch.tensor([[1.0, 0.5, -2.0, 3.0]], dtype=torch.float64)
    assert env.cost(x).item() == pytest.approx(-(10 * 1 + 3 * 0.25 + 0.1 * 4 + 0.1 * 9), rel=1e-15)
    # At the upright equilibrium with no torque only s moves: s' = 0.5 - r * 2 * dt.
    td = TensorDict({"observation": torch.tensor([[0.5, 0.0, 0.0, 2.0]], dtype=torch.float64),
                     "t": torch.zeros(1, 1, dtype=torch.int64),
                     "action": torch.zeros(1, 1, dtype=torch.float64)}, batch_size=[1])
    out = env._step(td)
    s1 = 0.5 - 0.055 * 2.0 * 0.02
    torch.testing.assert_close(out["observation"], torch.tensor([[s1, 0.0, 0.0, 2.0]], dtype=torch.float64))
    assert out["reward"].item() == pytest.approx(-(10 * s1 ** 2 + 0.1 * 2.0 ** 2), rel=1e-12)


# ---------------------------------------------------------------------------------------- reset / seeding
def test_start_options():
    o = SegwayEnv([3], start="orig", seed=0).reset()["observation"]
    torch.testing.assert_close(o, torch.tensor([[-1.0, -math.pi / 8, 0.0, 0.0]] * 3))
    o = SegwayEnv([500], start="random", seed=0, dtype=torch.float64).reset()["observation"]
    assert torch.all(o[:, 1].abs() <= math.pi / 4) and o[:, 1].std() > 0.3
    assert torch.all(o[:, 0] == -1) and torch.all(o[:, 2:] == 0)


def test_partial_reset_keeps_other_envs():
    env = SegwayEnv([6], start="random", seed=3)
    td = env.reset()
    for _ in range(4):
        td["action"] = torch.full((6, 1), 0.5)
        td = step_mdp(env.step(td))
    before_obs, before_t = td["observation"].clone(), td["t"].clone()
    mask = torch.tensor([True, False, True, False, False, False]).unsqueeze(-1)
    td["_reset"] = mask
    new = env.reset(td)
    keep = ~mask[:, 0]
    torch.testing.assert_close(new["observation"][keep], before_obs[keep], rtol=0, atol=0)
    assert torch.equal(new["t"][keep], before_t[keep]) and torch.all(before_t == 4)
    assert torch.all(new["t"][mask[:, 0]] == 0)
    fresh = new["observation"][mask[:, 0]]
    assert torch.all(fresh[:, 0] == -1) and torch.all(fresh[:, 1].abs() <= math.pi / 4)
    assert not torch.equal(fresh, before_obs[mask[:, 0]])


def _random_rollout(seed, steps=5):
    env = SegwayEnv([8], start="random", seed=seed)
    gen = torch.Generator().manual_seed(123)       # same actions for every env seed
    td = env.reset()
    obs = [td["observation"]]
    for _ in range(steps):
        td["action"] = (torch.rand(8, 1, generator=gen) * 10 - 5)
        td = step_mdp(env.step(td))
        obs.append(td["observation"])
    return torch.stack(obs)


def test_seeding():
    a, b, c = _random_rollout(7), _random_rollout(7), _random_rollout(8)
    assert torch.equal(a, b)
    assert not torch.allclose(a[0], c[0])
    env = SegwayEnv([4], start="random", seed=1)
    first = env.reset()["observation"]
    env.set_seed(1)
    assert torch.equal(env.reset()["observation"], first)


# ---------------------------------------------------------------------------------------- bad input
def test_bad_action_shape():
    env = SegwayEnv([4], seed=0)
    td = env.reset()
    td["action"] = torch.zeros(4, 2)
    with pytest.raises(ValueError, match=r"action must have shape \[4, 1\]"):
        env._step(td)
    td = env.reset()
    bad = TensorDict({"observation": td["observation"], "t": td["t"], "action": torch.zeros(4)},
                     batch_size=[4])
    with pytest.raises(ValueError, match=r"action must have shape \[4, 1\]"):
        env._step(bad)


def test_bad_observation():
    env = SegwayEnv([4], seed=0)
    td = env.reset()
    td["action"] = torch.zeros(4, 1)
    td["observation"] = td["observation"].double()
    with pytest.raises(ValueError, match=r"observation must have .*dtype torch\.float32"):
        env._step(td)


def test_outputs_do_not_alias_scratch_buffers():
    env = SegwayEnv([3], dtype=torch.float64, seed=0)
    td = env.reset()
    td["action"] = torch.full((3, 1), 2.0, dtype=torch.float64)
    first = env._step(td)
    kept = first.clone()
    second = env._step(first.set("action", torch.full((3, 1), -4.0, dtype=torch.float64)))
    assert not torch.equal(second["observation"], kept["observation"])
    assert (first.get("observation") == kept["observation"]).all()
    assert (first.get("reward") == kept["reward"]).all()


def test_bad_action_dtype():
    env = SegwayEnv([4], seed=0)
    td = env.reset()
    td["action"] = torch.zeros(4, 1, dtype=torch.float64)
    with pytest.raises(ValueError, match=r"action.*dtype torch\.float32"):
        env._step(td)


@pytest.mark.parametrize("bs", [0, -1, [4, 0], [], [2.5]])
def test_bad_batch_size(bs):
    with pytest.raises(ValueError, match="batch_size"):
        SegwayEnv(bs)


@pytest.mark.parametrize("kw,name", [
    ({"n_substeps": 0}, "n_substeps"), ({"dt": -0.02}, "dt"), ({"start": "upright"}, "start"),
    ({"integrator": "euler"}, "integrator"), ({"horizon": 0}, "horizon"), ({"Q": (1.0, 2.0)}, "Q"),
    ({"no_such_field": 1}, "no_such_field"),
])
def test_bad_params(kw, name):
    with pytest.raises(ValueError, match=name):
        SegwayEnv([2], **kw)


def test_bad_dtype():
    with pytest.raises(ValueError, match="dtype"):
        SegwayEnv([2], dtype=torch.int32)


# ---------------------------------------------------------------------------------------- horizon
def test_horizon_truncates():
    env = SegwayEnv([3], horizon=4, seed=0, dtype=torch.float64)
    td = env.reset()
    # upright at rest: never falls, so only the horizon can end the episode
    td["observation"] = torch.tensor([[0.0, 0.0, 0.0, 0.0]] * 3, dtype=torch.float64)
    for k in range(1, 5):
        td["action"] = torch.zeros(3, 1, dtype=torch.float64)
        td = env.step(td)
        nxt = td["next"]
        assert torch.all(nxt["t"] == k)
        assert torch.all(nxt["truncated"] == (k == 4)) and torch.all(nxt["done"] == (k == 4))
        assert not nxt["terminated"].any()
        td = step_mdp(td)
    roll = SegwayEnv([2], horizon=4, seed=0).rollout(10, break_when_any_done=True)
    assert roll.shape == (2, 4) and roll["next", "truncated"][:, -1].all()


def test_wrap_alpha_option():
    x0 = np.array([[0.0, 3.0, 20.0, 0.0]])
    plain, _ = run_torques(SegwayEnv([1], dtype=torch.float64, seed=0), x0, np.zeros((1, 1)))
    wrapped, _ = run_torques(SegwayEnv([1], dtype=torch.float64, seed=0, wrap_alpha=True), x0,
                             np.zeros((1, 1)))
    a = plain[0, 0, 1].item()
    assert a > math.pi
    assert wrapped[0, 0, 1].item() == pytest.approx(a - 2 * math.pi, abs=1e-12)
