"""Ship steering (thesis Appendix A.3): specs, hand-computed dynamics, gate / out-of-field events,
and the start state in both dtypes (test_ship_steering_episodes.py: reset, seeds, bad input, horizon).

Expected values come from numbers written out below or from ``_ref_step``, a plain-Python scalar
re-implementation (orientation-based segment test, theta wrapped after every sub-step), independent of
the batched tensor code.
"""
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from envs.ship_steering import SHIP_STEERING_PRESETS, ShipSteeringEnv, ShipSteeringParams

F64 = torch.float64
PI = math.pi
UMAX = PI / 12


# ---------------------------------------------------------------------------- plain-Python reference
def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _segments_cross(a, b, c, d):
    """Segment a-b meets segment c-d (end points included); parallel segments never do."""
    rx, ry, sx, sy = d[0] - c[0], d[1] - c[1], b[0] - a[0], b[1] - a[1]
    if _cross(rx, ry, sx, sy) == 0:
        return False
    o1 = _cross(sx, sy, c[0] - a[0], c[1] - a[1])  # side of c w.r.t. the motion
    o2 = _cross(sx, sy, d[0] - a[0], d[1] - a[1])
    o3 = _cross(rx, ry, a[0] - c[0], a[1] - c[1])  # side of a w.r.t. the gate
    o4 = _cross(rx, ry, b[0] - c[0], b[1] - c[1])
    return o1 * o2 <= 0 and o3 * o4 <= 0


def _ref_step(state, u, p: ShipSteeringParams):
    x, y, th, om = (float(s) for s in state)
    u = min(max(float(u), -p.u_max), p.u_max)
    for _ in range(p.n_steps):
        nx, ny = x + p.v * math.sin(th) * p.dt, y + p.v * math.cos(th) * p.dt
        nth = (th + om * p.dt + PI) % (2 * PI) - PI
        nom = om + (u - om) * p.dt / p.T
        out = not (p.field_low <= nx <= p.field_high and p.field_low <= ny <= p.field_high)
        gate = _segments_cross((x, y), (nx, ny), p.gate[0], p.gate[1])
        x, y, th, om = nx, ny, nth, nom
        if out:
            return (x, y, th, om), p.r_out, True
        if gate:
            return (x, y, th, om), 0.0, True
    return (x, y, th, om), -1.0, False


def _td(states, actions, dtype=F64, t=None):
    s = torch.as_tensor(states, dtype=dtype)
    B = s.shape[:-1]
    a = torch.as_tensor(actions, dtype=dtype).reshape(*B, 1)
    t = torch.zeros((*B, 1), dtype=torch.int64) if t is None else t
    return TensorDict(observation=s, action=a, t=t, batch_size=B)


def _one(env, state, u):
    out = env._step(_td([state], [u], dtype=env.dtype_))
    return out["observation"][0].tolist(), out["reward"].item(), out["terminated"].item()


# ---------------------------------------------------------------------------- specs
@pytest.mark.parametrize("preset", ["small", "big", "difficult"])
@pytest.mark.parametrize("batch", [[1], [64], [3, 5]])
def test_specs(preset, batch):
    env = ShipSteeringEnv(batch, preset, seed=0)
    assert env.dtype_ == F64
    check_env_specs(env)
    assert env.action_spec.shape == (*batch, 1)
    assert torch.allclose(env.action_spec.space.high, torch.full((*batch, 1), UMAX, dtype=F64))
    assert torch.allclose(env.action_spec.space.low, torch.full((*batch, 1), -UMAX, dtype=F64))


def test_presets_and_state_ranges():
    small, big, diff = (SHIP_STEERING_PRESETS[k] for k in ("small", "big", "difficult"))
    for p in (small, big, diff):
        assert (p.v, p.dt, p.T, p.u_max, p.horizon, p.gamma) == (3.0, 0.2, 5.0, PI / 12, 5000, 0.99)
    assert (small.n_steps, small.r_out, small.field_high, small.start) == (3, -100.0, 150.0, "fixed")
    assert small.gate == ((100.0, 120.0), (120.0, 100.0)) == diff.gate
    assert small.start_state == (0.0, 0.0, PI / 2, 0.0)
    assert (diff.n_steps, diff.r_out, diff.field_high) == (1, -10000.0, 150.0)
    assert (big.n_steps, big.r_out, big.field_high, big.start) == (3, -100.0, 1000.0, "uniform")
    assert big.gate == ((350.0, 400.0), (450.0, 400.0))
    env = ShipSteeringEnv([2], "big", gate=((900, 920), (920, 900)))
    assert env.params.gate == ((900, 920), (920, 900)) and env.params.field_high == 1000.0
    assert env.horizon == 5000 and env.gamma == 0.99
    env = ShipSteeringEnv([2], "small")
    torch.testing.assert_close(env.state_low, torch.tensor([0.0, 0.0, -PI, -UMAX], dtype=F64))
    torch.testing.assert_close(env.state_high, torch.tensor([150.0, 150.0, PI, UMAX], dtype=F64))
    torch.testing.assert_close(ShipSteeringEnv([1], "big").state_high,
                               torch.tensor([1000.0, 1000.0, PI, UMAX], dtype=F64))


# ---------------------------------------------------------------------------- dynamics
def test_hand_computed_step():
    """State (10, 20, 0.3, 0.05), u = 0.1, n = 3, v dt = 0.6, dt / T = 0.04:
    sub-step 1: x = 10 + 0.6 sin 0.3 = 10.177312123996805, y = 20 + 0.6 cos 0.3 = 20.573201893475364,
                theta = 0.3 + 0.05 * 0.2 = 0.31, omega = 0.05 + (0.1 - 0.05) * 0.04 = 0.052
    sub-step 2: x = 10.36034730586287, y = 21.14460203540679, theta = 0.3204, omega = 0.05392
    sub-step 3: x = 10.54931504362761, y = 21.71406774472042, theta = 0.331184, omega = 0.0557632
    """
    env = ShipSteeringEnv([1], "small")
    s, r, term = _one(env, (10.0, 20.0, 0.3, 0.05), 0.1)
    torch.testing.assert_close(torch.tensor(s, dtype=F64),
                               torch.tensor([10.54931504362761, 21.71406774472042, 0.331184, 0.0557632],
                                            dtype=F64), rtol=0, atol=1e-12)
    assert r == -1.0 and term is False
    # the same numbers from the plain-Python reference
    torch.testing.assert_close(torch.tensor(s, dtype=F64), torch.tensor(_ref_step((10, 20, 0.3, 0.05), 0.1,
                                                                                  env.params)[0], dtype=F64))
    # difficult: one sub-step only
    s, r, term = _one(ShipSteeringEnv([1], "difficult"), (10.0, 20.0, 0.3, 0.05), 0.1)
    torch.testing.assert_close(torch.tensor(s, dtype=F64),
                               torch.tensor([10.177312123996805, 20.573201893475364, 0.31, 0.052], dtype=F64),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("batch", [[1], [4], [1, 1]])
def test_step_does_not_modify_its_input(batch):
    env = ShipSteeringEnv(batch, "big", seed=0)
    td = env.reset()
    td["action"] = torch.full((*batch, 1), 0.1, dtype=F64)
    before = td.clone()
    out = env.step(td)
    assert torch.equal(out["observation"], before["observation"])
    assert torch.equal(out["action"], before["action"]) and torch.equal(out["t"], before["t"])
    assert not torch.equal(out["next", "observation"], before["observation"])


def test_action_is_clipped_and_theta_wrapped():
    env = ShipSteeringEnv([1])
    big_u = _one(env, (50.0, 50.0, 0.0, 0.0), 5.0)
    max_u = _one(env, (50.0, 50.0, 0.0, 0.0), UMAX)
    assert big_u == max_u
    # omega = pi/12 for 3 sub-steps from theta = pi - 0.05: theta = pi - 0.05 + 0.6 pi/12 - 2 pi
    s, _, _ = _one(env, (50.0, 50.0, PI - 0.05, UMAX), UMAX)
    assert s[2] == pytest.approx(PI - 0.05 + 0.6 * UMAX - 2 * PI, abs=1e-12)
    assert -PI <= s[2] < PI


def test_batched_matches_reference_on_random_states():
    p = SHIP_STEERING_PRESETS["small"]
    g = torch.Generator().manual_seed(1)
    n = 128
    s = torch.stack([torch.rand(n, generator=g) * 150, torch.rand(n, generator=g) * 150,
                     (torch.rand(n, generator=g) * 2 - 1) * PI, (torch.rand(n, generator=g) * 2 - 1) * UMAX],
                    -1).to(F64)
    # put a quarter of the ships right in front of the gate so that crossings happen
    s[: n // 4, 0:2] = 106.0 + 6 * torch.rand(n // 4, 2, generator=g).to(F64)
    s[: n // 4, 2] = PI / 4 + 0.3 * (torch.rand(n // 4, generator=g).to(F64) - 0.5)
    env = ShipSteeringEnv([n], "small")
    n_gate = n_out = 0
    for k in range(8):
        u = ((torch.rand(n, generator=g) * 2.4 - 1.2) * UMAX).to(F64)  # some outside the box: clipped
        out = env._step(_td(s, u))
        for i in range(n):
            ref_s, ref_r, ref_term = _ref_step(s[i].tolist(), u[i].item(), p)
            torch.testing.assert_close(out["observation"][i], torch.tensor(ref_s, dtype=F64),
                                       rtol=0, atol=1e-9)
            assert out["reward"][i, 0].item() == ref_r and out["terminated"][i, 0].item() == ref_term
            n_gate += ref_term and ref_r == 0.0
            n_out += ref_term and ref_r == p.r_out
        s = out["observation"]
    assert n_gate > 0 and n_out > 0


# ---------------------------------------------------------------------------- gate and field
D = 3 * 0.2 * math.sqrt(0.5)  # one sub-step along heading pi/4 moves x and y by 0.6 / sqrt 2 each


def test_gate_crossing():
    env = ShipSteeringEnv([1], "small")
    # heading pi/4 (along (1, 1)) towards the gate x + y = 220, 100 <= x <= 120.
    # From (109, 109) the gate line is sqrt(2) = 1.414 m away: crossed in sub-step 3 (1.2 < 1.414 < 1.8).
    s, r, term = _one(env, (109.0, 109.0, PI / 4, 0.0), 0.0)
    assert (r, term) == (0.0, True)
    assert s[0] == pytest.approx(109 + 3 * D) and s[1] == pytest.approx(109 + 3 * D)
    # From (108, 108) it is 2.83 m away: stops short.
    s, r, term = _one(env, (108.0, 108.0, PI / 4, 0.0), 0.0)
    assert (r, term) == (-1.0, False)
    assert s[0] == pytest.approx(108 + 3 * D)
    # Crossing the gate *line* x + y = 220 beyond the end point (120, 100): no crossing.
    s, r, term = _one(env, (129.0, 90.0, PI / 4, 0.0), 0.0)
    assert (r, term) == (-1.0, False)
    # Crossing from the other side (heading -3 pi / 4).
    _, r, term = _one(env, (111.0, 111.0, -3 * PI / 4, 0.0), 0.0)
    assert (r, term) == (0.0, True)
    # Crossing in sub-step 1 (0.42 m away): the ship stops there; later sub-steps do not move it
        # (theta = pi/4 + 0.05 * 0.2, omega = 0.05 + (0.2 - 0.05) * 0.04 = 0.056).
    s, r, term = _one(env, (109.7, 109.7, PI / 4, 0.05), 0.2)
    assert (r, term) == (0.0, True)
    torch.testing.assert_close(torch.tensor(s, dtype=F64),
                               torch.tensor([109.7 + D, 109.7 + D, PI / 4 + 0.01, 0.056],
                                            dtype=F64))
    # Moving parallel to the gate, 0.7 m off its line: no crossing.
    _, r, term = _one(env, (104.0, 115.0, 3 * PI / 4, 0.0), 0.0)
    assert (r, term) == (-1.0, False)
    # Moving along the gate's own line (exactly: a vertical gate and heading 0): parallel, never a
    # crossing (there is no single intersection point).
    env = ShipSteeringEnv([1], "small", gate=((50.0, 10.0), (50.0, 20.0)))
    _, r, term = _one(env, (50.0, 12.0, 0.0, 0.0), 0.0)
    assert (r, term) == (-1.0, False)


def test_big_gates():
    # MushroomRL gate (350, 400)-(450, 400); heading 0 moves +y by 0.6 per sub-step.
    _, r, term = _one(ShipSteeringEnv([1], "big"), (400.0, 399.0, 0.0, 0.0), 0.0)
    assert (r, term) == (0.0, True)
    rele = ShipSteeringEnv([1], "big", gate=((900, 920), (920, 900)))
    _, r, term = _one(rele, (400.0, 399.0, 0.0, 0.0), 0.0)
    assert (r, term) == (-1.0, False)
    _, r, term = _one(rele, (909.0, 909.0, PI / 4, 0.0), 0.0)
    assert (r, term) == (0.0, True)


def test_leaving_the_field():
    for preset, r_out in (("small", -100.0), ("difficult", -10000.0)):
        env = ShipSteeringEnv([1], preset)
        # heading pi/2 = +x: 149.5 + 0.6 > 150 in sub-step 1; the ship stays at the sub-step that left.
        s, r, term = _one(env, (149.5, 50.0, PI / 2, 0.0), 0.0)
        assert (r, term) == (r_out, True)
        assert s[0] == pytest.approx(150.1) and s[1] == pytest.approx(50.0)
        # heading pi = -y: 0.3 - 0.6 < 0
        s, r, term = _one(env, (50.0, 0.3, PI, 0.0), 0.0)
        assert (r, term) == (r_out, True) and s[1] == pytest.approx(-0.3)
        # exactly on the boundary is inside (strict test): x = 150 + 0.6 sin(0) = 150 while sailing along it
        s, r, term = _one(env, (150.0, 50.0, 0.0, 0.0), 0.0)
        assert (r, term) == (-1.0, False) and s[0] == 150.0


def test_out_takes_precedence_over_gate():
    gate = ((149.9, 10.0), (149.9, 20.0))
    env = ShipSteeringEnv([1], "small", gate=gate)
    # sub-step 1 goes from x = 149.7 to 150.3: crosses the gate at 149.9 and leaves the field.
    _, r, term = _one(env, (149.7, 15.0, PI / 2, 0.0), 0.0)
    assert (r, term) == (-100.0, True)
    # gate crossed in sub-step 1 (149.0 -> 149.6 over x = 149.3), sub-step 2 would leave: gate wins.
    env = ShipSteeringEnv([1], "small", gate=((149.3, 10.0), (149.3, 20.0)))
    s, r, term = _one(env, (149.0, 15.0, PI / 2, 0.0), 0.0)
    assert (r, term) == (0.0, True) and s[0] == pytest.approx(149.6)


def test_events_in_one_batch():
    """Each row ends (or not) on its own, in any batch shape."""
    env = ShipSteeringEnv([2, 2], "small")
    states = [[(109.0, 109.0, PI / 4, 0.0), (108.0, 108.0, PI / 4, 0.0)],
              [(149.5, 50.0, PI / 2, 0.0), (10.0, 20.0, 0.3, 0.05)]]
    out = env._step(_td(states, [[0.0, 0.0], [0.0, 0.1]]))
    assert out["reward"].squeeze(-1).tolist() == [[0.0, -1.0], [-100.0, -1.0]]
    assert out["terminated"].squeeze(-1).tolist() == [[True, False], [True, False]]
    assert out["done"].squeeze(-1).tolist() == [[True, False], [True, False]]
    torch.testing.assert_close(out["observation"][1, 1], torch.tensor(
        [10.54931504362761, 21.71406774472042, 0.331184, 0.0557632], dtype=F64))


# ---------------------------------------------------------------------------- start state
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("u", [0.0, -UMAX])
def test_first_steps_from_start_do_not_end(dtype, u):
    """The small start (0, 0, pi/2, 0) sits on the field's corner heading along y = 0."""
    env = ShipSteeringEnv([2], "small", dtype=dtype, seed=0)
    td = env.reset()
    assert td["observation"].dtype == dtype
    torch.testing.assert_close(td["observation"], torch.tensor([[0.0, 0.0, PI / 2, 0.0]] * 2, dtype=dtype))
    for k in range(20):
        td["action"] = torch.full((2, 1), u, dtype=dtype)
        td = env.step(td)["next"]
        assert not td["done"].any(), f"step {k}: {td['observation']}"
        assert (td["reward"] == -1).all()
    assert td["observation"][0, 0].item() > 20  # it did move (20 steps x 1.8 m when u = 0)


def test_float32_needs_the_boundary_tolerance():
    assert ShipSteeringEnv([1], dtype=torch.float32).boundary_tol == 1e-3
    assert ShipSteeringEnv([1]).boundary_tol == 0.0
    env = ShipSteeringEnv([1], "small", dtype=torch.float32, boundary_tol=0.0)
    td = env.reset()
    td["action"] = torch.zeros(1, 1)
    out = env.step(td)["next"]
    assert out["terminated"].item() and out["reward"].item() == -100.0  # y = -8e-8 < 0


def test_big_start_is_uniform_over_the_field():
    env = ShipSteeringEnv([2000], "big", seed=0)
    s = env.reset()["observation"]
    assert (s[:, :2] >= 0).all() and (s[:, :2] <= 1000).all()
    assert (s[:, 2] >= -PI).all() and (s[:, 2] < PI).all() and (s[:, 3] == 0).all()
    assert abs(s[:, 0].mean().item() - 500) < 30 and abs(s[:, 2].mean().item()) < 0.2
    assert s[:, 0].std().item() == pytest.approx(1000 / math.sqrt(12), rel=0.1)
