"""GraphEnv's lean step_and_maybe_reset against TorchRL's generic one (wrap_env(lean=False)).

Both paths are stepped from the same seed through partial resets; every entry of every collected
step must be bit-identical, and so must every entry the env and its reset write in the tensordict
the next cycle starts from."""
import pytest
import torch
from block_run import two_level_graph
from torchrl.collectors import Collector
from torchrl.envs import StepCounter

from envs import ShipSteeringEnv
from hcgl_torchrl.experiments.ship_steering import FixedProportional, FixedSetPoint, ship_steering_graph
from hcgl_torchrl.graph.env import GraphEnv


def _ship(lean, tiny_env=None):
    # big preset: uniform (random) starts, so a reset draws from the env's generator; a short horizon
    # and early exits from the field give both partial and full resets
    env = ShipSteeringEnv([2, 8], preset="big", seed=3, horizon=15)
    pol = ship_steering_graph(FixedSetPoint(seed=1), FixedProportional()).compile(env=env)
    return pol, pol.wrap_env(env, lean=lean)


def _tiny(lean, tiny_env):
    """The two-level C_H/C_L graph on the tiny env (x' = x + 1 from per-env starts, terminated at 8,
    truncated at 6: envs end at different times, so resets are partial), opted into the lean path."""
    lean_env = type("LeanTinyEnv", (tiny_env,), {"lean_step": True})
    pol = two_level_graph().compile(state_dim=1, action_dim=1)
    env = lean_env(torch.tensor([[0.0, 3.0, 5.0], [1.0, 2.0, 4.0]]), terminate_at=8, horizon=6)
    return pol, pol.wrap_env(env, lean=lean)


def _assert_same(a, b, keys=None, where=""):
    ka, kb = set(a.keys(True, True)), set(b.keys(True, True))
    if keys is None:
        assert ka == kb, f"{where}: keys differ: {sorted(map(str, ka ^ kb))}"
        keys = ka
    for key in keys:
        u, v = a.get(key), b.get(key)
        assert u.dtype == v.dtype and u.shape == v.shape, f"{where}: {key}: {u.dtype}{list(u.shape)} vs {v.dtype}{list(v.shape)}"
        assert torch.equal(u, v), f"{where}: {key} differs"


@pytest.mark.parametrize("make", [_ship, _tiny], ids=["ship_fig41", "tiny_two_level"])
def test_lean_step_and_maybe_reset_equals_torchrl(make, tiny_env):
    (pl, el), (pg, eg) = make(True, tiny_env), make(False, tiny_env)
    assert el.lean_applies() and not eg.lean_applies()
    env_keys = list(eg.observation_spec.keys(True, True)) + list(eg.done_keys)
    tl, tg = el.reset(), eg.reset()
    partial = full = 0
    with torch.no_grad():
        for i in range(40):
            tl, tg = pl(tl), pg(tg)
            sl, tl = el.step_and_maybe_reset(tl)
            sg, tg = eg.step_and_maybe_reset(tg)
            _assert_same(sl, sg, where=f"step {i}")                    # what a collector stores
            _assert_same(tl, tg, keys=env_keys, where=f"next root {i}")  # what the env and its reset write
            d = int(sg["next", "done"].sum())
            partial += 0 < d < sg.numel()
            full += d == sg.numel()
    assert partial >= 3, partial                              # partial resets were exercised
    assert full >= 1 or make is _tiny, full                   # and full ones (all envs at once)


@pytest.mark.parametrize("make", [_ship, _tiny], ids=["ship_fig41", "tiny_two_level"])
def test_collected_batches_equal(make, tiny_env):
    """A TorchRL Collector over each path: every entry of two successive [R, E, T] batches."""
    out = []
    for lean in (True, False):
        pol, env = make(lean, tiny_env)
        col = Collector(env, pol, frames_per_batch=env.batch_size.numel() * 12, total_frames=-1,
                        auto_register_policy_transforms=False, device=env.device)
        it = iter(col)
        out.append([next(it).clone(), next(it).clone()])
        col.shutdown()
    for j, (a, b) in enumerate(zip(*out)):
        _assert_same(a, b, where=f"batch {j}")
    assert bool(out[1][1]["next", "done"].any())      # the batches went through resets


def test_lean_path_falls_back_where_it_does_not_apply(tiny_env):
    pol, env = _ship(True)
    assert env.lean_applies()
    env.append_transform(StepCounter())                  # a transform the lean path does not know
    assert not env.lean_applies()
    td = env.step_and_maybe_reset(pol(env.reset()))[0]   # TorchRL's path: StepCounter ran
    assert ("next", "step_count") in td.keys(True, True)
    pol, env = _tiny(True, tiny_env)
    plain = pol.wrap_env(tiny_env(torch.zeros(2, 3)))
    assert env.lean_applies() and not plain.lean_applies()   # the env must opt in (lean_step)


def test_graph_env_validates_lean(tiny_env):
    pol, env = _tiny(True, tiny_env)
    with pytest.raises(ValueError, match="lean must be True or False, got 'yes'"):
        GraphEnv(env.base_env, env.transform.clone(), lean="yes")
