"""The runs rule (hcgl_torchrl.graph.runs): [R, E] as is, [E] -> [1, E] or [R, E / R], [] -> [1, 1].

Expected values are the counter envs' closed-form returns (graph_env_helpers); run r's data must come
from sub-envs r * E/R .. (r + 1) * E/R - 1, which the counter observes as its own index.
"""
import math

import gymnasium as gym
import pytest
import torch
from graph_env_helpers import GAMMA, CounterEnv, IndexGymEnv, counter_return
from torchrl.collectors import Collector
from torchrl.envs import GymEnv, GymWrapper, SerialEnv
from torchrl.envs.utils import check_env_specs

from hcgl_torchrl import ACTION, STATE, ControlGraph, FunctionBlock, HoldBlock, as_runs_env
from hcgl_torchrl.graph import RunsEnv
from hcgl_torchrl.runtime.trainer import Trainer


def act_t():
    """The policy a = t (the counter's step count, second observation entry)."""
    g = ControlGraph()
    g.add("pi", FunctionBlock(lambda x: x[..., 1:2]))
    return g.data(STATE, "pi").data("pi", ACTION)


def vector_counter(E, horizon=2):
    fns = [lambda i=i: IndexGymEnv(i, horizon) for i in range(E)]
    return GymWrapper(gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP))


@pytest.mark.parametrize("shape,runs,mapped", [((), None, (1, 1)), ((), 1, (1, 1)), ((6,), None, (1, 6)),
                                               ((6,), 3, (3, 2)), ((6,), 6, (6, 1))])
def test_mapping_shapes_specs_and_sub_env_ownership(shape, runs, mapped):
    inner = CounterEnv(shape)
    env = as_runs_env(inner, runs)
    assert isinstance(env, RunsEnv) and env.batch_size == torch.Size(mapped)
    check_env_specs(env)
    td = env.rollout(5, break_when_any_done=False)       # horizons 2 and 3: partial resets on the way
    R, E = mapped
    owner = torch.arange(R * E, dtype=torch.float32).reshape(R, E)   # run r, env j -> sub-env r * E + j
    assert torch.equal(td["observation"][..., 0], owner[..., None].expand(R, E, 5))
    t_even, t_odd = [0, 1, 0, 1, 0], [0, 1, 2, 0, 1]           # steps since reset, h = 2 (even) / 3 (odd)
    expect = torch.tensor([t_odd if i % 2 else t_even for i in range(R * E)], dtype=torch.float32)
    assert torch.equal(td["observation"][..., 1], expect.reshape(R, E, 5))


def test_rr_env_is_returned_unchanged_and_compile_keeps_it():
    env = CounterEnv((2, 3))
    assert as_runs_env(env) is env and as_runs_env(env, 2) is env
    pol = act_t().compile(env=env)
    assert pol.runs == 2 and pol.env_batch == torch.Size([2, 3])
    assert pol.wrap_env(env).base_env is env                # no wrapper on the [R, E] path


def test_seed_gamma_and_close_pass_through():
    inner = CounterEnv((4,))
    env = as_runs_env(inner, 2)
    assert env.set_seed(7) == inner.set_seed(7) and inner.seeds == [7, 7]
    assert env.gamma == GAMMA
    assert not hasattr(as_runs_env(GymEnv("Pendulum-v1")), "gamma")
    env.close()
    assert inner.is_closed


def test_step_and_maybe_reset_and_collector():
    env = as_runs_env(CounterEnv((4,)), 2)
    td = env.reset()
    ts = []
    for _ in range(4):
        td["action"] = torch.zeros(2, 2, 1)
        _, td = env.step_and_maybe_reset(td)
        ts.append(td["observation"][..., 1].clone())
    # after 4 steps: even sub-envs (h = 2) restarted twice, odd ones (h = 3) once
    assert torch.equal(torch.stack(ts, -1)[0, 0], torch.tensor([1.0, 0.0, 1.0, 0.0]))
    assert torch.equal(torch.stack(ts, -1)[0, 1], torch.tensor([1.0, 2.0, 0.0, 1.0]))
    col = Collector(env, None, frames_per_batch=12, total_frames=24)
    shapes = [b.shape for b in col]
    col.shutdown()
    assert shapes == [torch.Size([2, 2, 3])] * 2


@pytest.mark.parametrize("make,runs,horizon", [
    (lambda: CounterEnv((4,)), 2, 2),               # [E] torch env, runs=2
    (lambda: CounterEnv(()), None, 3),               # unbatched
    (lambda: CounterEnv((2, 2)), None, 2),           # [R, E]
    (lambda: vector_counter(4), 2, 2),               # gymnasium SyncVectorEnv through GymWrapper, runs=2
    (lambda: SerialEnv(2, [lambda: CounterEnv(()), lambda: CounterEnv((), first_index=1)]), 2, 2),  # SerialEnv
])
def test_compile_wrap_rollout_trainer_returns_by_hand(make, runs, horizon):
    env = make()
    if horizon != 2:
        env = CounterEnv((), horizon=horizon)
    pol = act_t().compile(env=env, runs=runs)
    R, E = pol.env_batch
    tenv = pol.wrap_env(env)
    assert tenv.batch_size == torch.Size([R, E])
    td = tenv.rollout(4, pol, break_when_any_done=False)
    torch.testing.assert_close(td["action"], td["observation"][..., 1:2])
    tr = Trainer(env, pol, train_episodes=2, eval_episodes=E, steps_per_batch=3, gamma=GAMMA)
    assert (tr.R, tr.E) == (R, E)
    res = tr.train_epoch(1)
    # each run's E evaluation episodes are its sub-envs' first ones (all start at step 0)
    J = [sum(counter_return(r * E + j, horizon)[0] for j in range(E)) / E for r in range(R)]
    L = [sum(counter_return(r * E + j, horizon)[1] for j in range(E)) / E for r in range(R)]
    torch.testing.assert_close(res.J.double(), torch.tensor(J, dtype=torch.float64))
    torch.testing.assert_close(res.L.double(), torch.tensor(L, dtype=torch.float64))


def test_pendulum_unbatched_trainer_matches_gymnasium():
    """GymEnv("Pendulum-v1") (batch []) as [1, 1]: J and L of the evaluation episode equal a
    gymnasium simulation (zero torque) from the same start state."""
    env = GymEnv("Pendulum-v1")
    env.set_seed(0)
    g = ControlGraph()
    g.add("pi", FunctionBlock(lambda x: 0 * x[..., :1]))
    pol = g.data(STATE, "pi").data("pi", ACTION).compile(env=env)
    assert (pol.runs, tuple(pol.env_batch)) == (1, (1, 1))
    tr = Trainer(env, pol, train_episodes=0, eval_episodes=1, steps_per_batch=100, gamma=0.9)
    res = tr.evaluate(0, keep_batches=True)
    first = tr.last_eval_batches[0][0, 0, 0]
    assert bool(first["is_init"])
    cos, sin, thdot = first["observation"].double().tolist()
    sim = gym.make("Pendulum-v1")
    sim.reset(seed=0)
    sim.unwrapped.state = [math.atan2(sin, cos), thdot]
    J, L, done = 0.0, 0, False
    while not done:
        _, r, term, trunc, _ = sim.step([0.0])
        J += 0.9 ** L * r
        L += 1
        done = term or trunc
    assert L == 200 and float(res.L[0]) == 200
    assert float(res.J[0]) == pytest.approx(J, rel=1e-4)


@pytest.mark.parametrize("shape,runs,fix", [
    ((2, 2, 2), None, "flatten it"),
    ((6,), 4, "num_envs = runs * envs_per_run"),
    ((), 2, "SerialEnv(2"),
    ((2, 3), 3, "batch_size=[3, E]"),
    ((4,), 0, "positive int"),
])
def test_refused_shapes_name_the_rule_and_the_fix(shape, runs, fix):
    env = CounterEnv(shape)
    with pytest.raises(ValueError, match="as_runs_env") as err:
        act_t().compile(env=env, runs=runs)
    msg = str(err.value)
    assert fix in msg and "\n" not in msg
    if runs is None:
        assert "[R, E]" in msg and "[E]" in msg and "[]" in msg


def test_wrap_env_uses_the_compiled_runs_and_trainer_needs_gamma():
    pol = act_t().compile(env=CounterEnv((6,)), runs=3)
    assert pol.wrap_env(CounterEnv((6,))).batch_size == torch.Size([3, 2])
    with pytest.raises(ValueError, match=r"wrap_env: this graph was compiled for runs=3; .*num_envs = runs \* envs_per_run"):
        pol.wrap_env(CounterEnv((4,)))
    with pytest.raises(ValueError, match=r"pass Trainer\(\.\.\., gamma="):
        Trainer(GymEnv("Pendulum-v1"), act_t().compile(env=GymEnv("Pendulum-v1")), train_episodes=1,
                eval_episodes=1)


def test_fused_and_stock_transforms_agree_on_a_mapped_env():
    g = act_t()
    g.add("hold", HoldBlock()).data(STATE, "hold")       # a carried key for the primer
    pol = g.compile(env=CounterEnv((4,)), runs=2)
    fused, stock = pol.wrap_env(CounterEnv((4,)), fused=True), pol.wrap_env(CounterEnv((4,)), fused=False)
    check_env_specs(fused)
    check_env_specs(stock)
    a = fused.rollout(6, pol, break_when_any_done=False)
    b = stock.rollout(6, pol, break_when_any_done=False)
    for key in a.keys(True, True):
        torch.testing.assert_close(a[key], b[key], msg=str(key))
    # 6 cycles: h = 2 envs start at cycles 0, 2, 4, h = 3 envs at 0, 3
    assert a["is_init"][..., 0].sum(-1).tolist() == [[3, 2], [3, 2]]


def test_learner_runs_must_match_the_env_runs():
    """A learner built for 4 runs on an env mapped to 1 run is refused at compile, with the fix."""
    from hcgl_torchrl import REWARD, ControlBlock
    from hcgl_torchrl.graph import ShapeMismatchError
    from hcgl_torchrl.learners import GPOMDP, FixedStep
    from hcgl_torchrl.policies import GaussianPolicy

    pol = GaussianPolicy(2, 1, std=1.0, n_runs=4, seed=0)
    g = ControlGraph()
    g.add("C", ControlBlock(pol, learner=GPOMDP(pol, n_episodes=1, step=FixedStep(0.1))))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    env = CounterEnv([8])
    with pytest.raises(ShapeMismatchError, match=r"block 'C': its policy GaussianPolicy has n_runs=4, but the env "
                                                 r"maps to 1 run\(s\); pass compile\(env=env, runs=4\)"):
        g.compile(env=env)
    assert g.compile(env=env, runs=4).env_batch == torch.Size([4, 2])
