"""Hand-computed control-cycle traces on the tiny deterministic env (thesis §4.1 semantics)."""
import pytest
import torch

from hcgl_torchrl import (ACTION, REWARD, STATE, ConstantBlock, ControlBlock, ControlGraph, FunctionBlock,
                          HoldBlock, RewardAccumulator, SelectorBlock)


def _trace(td, key, env=(0,)):
    """``key`` over time in env ``env`` of the ``[1, E]`` rollout an ``[E]`` tiny env is mapped to."""
    return td[key][0][(*env, slice(None))].squeeze(-1).tolist()


def two_level(mode="discounted", gamma=0.5):
    """C_H decides on C_L's alarm (C_L: horizon 2, action 1); C_H outputs 10 * x."""
    g = ControlGraph()
    g.add("C_H", ControlBlock(lambda x: 10 * x))
    g.add("C_L", ControlBlock(lambda s: torch.ones_like(s[..., :1]), horizon=2))
    g.add("acc", RewardAccumulator(mode, gamma))
    g.data(STATE, "C_H").data(STATE, "C_L").data("C_H", "C_L").data("C_L", ACTION)
    g.alarm("C_L", "C_H").data(REWARD, "acc").alarm("C_L", "acc")
    g.add("hold", HoldBlock()).data(STATE, "hold").alarm("C_L", "hold")
    return g


def test_high_level_holds_until_low_level_alarm(tiny_env):
    env = tiny_env([0.0])
    pol = two_level().compile(env=env)
    td = pol.wrap_env(env).rollout(10, pol)
    # x_t = t; C_L ends its induced episode (horizon 2) at t = 2, 5, 8 and raises its alarm there
    assert _trace(td, ("next", "hcgl", "C_L", "alarm")) == [0, 0, 1, 0, 0, 1, 0, 0, 1, 0]
    # C_H sees the alarm one cycle later and decides at t = 0 (is_init), 3, 6, 9
    assert _trace(td, ("hcgl", "C_H", "decision")) == [1, 0, 0, 1, 0, 0, 1, 0, 0, 1]
    assert _trace(td, ("hcgl", "C_H", "out")) == [0, 0, 0, 30, 30, 30, 60, 60, 60, 90]
    # the hold latches the state on the same cycles
    assert _trace(td, ("hcgl", "hold", "out")) == [0, 0, 0, 3, 3, 3, 6, 6, 6, 9]
    # a block without alarm inputs runs every cycle
    assert _trace(td, ("hcgl", "C_L", "decision")) == [1] * 10
    assert _trace(td, ("hcgl", "C_L", "state", "n")) == [0, 1, 2, 0, 1, 2, 0, 1, 2, 0]
    assert _trace(td, "observation") == list(range(10))


@pytest.mark.parametrize("mode,expected", [
    # r_t = t (reward of the transition into x_t), 0 at the first cycle; reset on the alarm received at 3, 6, 9
    ("discounted", [0, 1, 1 + .5 * 2, 1 + .5 * 2 + .25 * 3, 4, 4 + .5 * 5, 4 + .5 * 5 + .25 * 6, 7, 7 + .5 * 8,
                    7 + .5 * 8 + .25 * 9]),
    # the discount runs on from the episode start (r_t weighted 0.5^(t-1)), only the sum restarts
    ("episode_discounted", [0, 1, 1 + .5 * 2, 1 + .5 * 2 + .25 * 3, .125 * 4, .125 * 4 + .5 ** 4 * 5,
                            .125 * 4 + .5 ** 4 * 5 + .5 ** 5 * 6, .5 ** 6 * 7, .5 ** 6 * 7 + .5 ** 7 * 8,
                            .5 ** 6 * 7 + .5 ** 7 * 8 + .5 ** 8 * 9]),
    ("sum", [0, 1, 3, 6, 4, 9, 15, 7, 15, 24]),
    ("mean", [0, 1, 1.5, 2, 4, 4.5, 5, 7, 7.5, 8]),
])
def test_accumulator_values(tiny_env, mode, expected):
    env = tiny_env([0.0])
    pol = two_level(mode, gamma=0.5).compile(env=env)
    td = pol.wrap_env(env).rollout(10, pol)
    assert _trace(td, ("hcgl", "acc", "out")) == pytest.approx(expected)
    assert _trace(td, ("hcgl", "acc", "steps")) == [0, 1, 2, 3, 1, 2, 3, 1, 2, 3]


def test_only_selected_chain_runs(tiny_env):
    """idx = (x >= 3): chain 0 drives +1, chain 1 drives -1, so x goes 0 1 2 3 2 3 2 ..."""
    g = ControlGraph()
    g.add("idx", FunctionBlock(lambda x: (x >= 3).float()))
    g.add("C_a", ControlBlock(lambda s: torch.ones_like(s), horizon=2))
    g.add("C_b", ControlBlock(lambda s: -torch.ones_like(s), horizon=2))
    g.add("sel", SelectorBlock([["C_a"], ["C_b"]]))
    g.data(STATE, "idx").data("idx", "sel").data(STATE, "sel").data("sel", ACTION)
    env = tiny_env([0.0])
    pol = g.compile(env=env)
    td = pol.wrap_env(env).rollout(8, pol)
    assert _trace(td, "observation") == [0, 1, 2, 3, 2, 3, 2, 3]
    assert _trace(td, "action") == [1, 1, 1, -1, 1, -1, 1, -1]
    # C_a: decides where chain 0 is active; ends its episode (n == 2) at t = 2; re-entering resets it
    assert _trace(td, ("hcgl", "C_a", "decision")) == [1, 1, 1, 0, 1, 0, 1, 0]
    assert _trace(td, ("next", "hcgl", "C_a", "alarm")) == [0, 0, 1, 0, 0, 0, 0, 0]
    assert _trace(td, ("next", "hcgl", "C_a", "state", "n")) == [1, 2, 0, 0, 1, 1, 1, 1]
    # C_b: never active before t = 3, so its state and output stay untouched there
    assert _trace(td, ("hcgl", "C_b", "decision")) == [0, 0, 0, 1, 0, 1, 0, 1]
    assert _trace(td, ("next", "hcgl", "C_b", "state", "n")) == [0, 0, 0, 1, 1, 1, 1, 1]
    assert _trace(td, ("hcgl", "C_b", "out")) == [0, 0, 0, -1, -1, -1, -1, -1]
    assert not td["next", "hcgl", "C_b", "alarm"].any()


def test_is_init_after_partial_reset_opens_gates(tiny_env):
    """Env 1 starts at 5 and terminates on reaching 7 (t = 1); only its gates open at t = 2."""
    g = ControlGraph()
    g.add("C_H", ControlBlock(lambda x: x + 100))
    g.add("C_L", ControlBlock(lambda s: torch.ones_like(s[..., :1]), horizon=50))
    g.add("hold", HoldBlock())
    g.data(STATE, "C_H").data(STATE, "C_L").data("C_H", "C_L").data("C_L", ACTION).data(STATE, "hold")
    g.alarm("C_L", "C_H").alarm("C_L", "hold")
    env = tiny_env([0.0, 5.0], terminate_at=7)
    pol = g.compile(env=env)
    td = pol.wrap_env(env).rollout(5, pol, break_when_any_done=False)
    assert _trace(td, "observation", (1,)) == [5, 6, 5, 6, 5]
    assert _trace(td, "is_init", (1,)) == [1, 0, 1, 0, 1]
    assert _trace(td, ("hcgl", "C_H", "decision"), (1,)) == [1, 0, 1, 0, 1]
    assert _trace(td, ("hcgl", "C_H", "decision"), (0,)) == [1, 0, 0, 0, 0]
    assert _trace(td, ("hcgl", "C_H", "out"), (1,)) == [105, 105, 105, 105, 105]
    assert _trace(td, ("hcgl", "hold", "out"), (0,)) == [0, 0, 0, 0, 0]
    assert _trace(td, ("hcgl", "C_L", "state", "n"), (1,)) == [0, 1, 0, 1, 0]


def test_last_action_interface_and_constant(tiny_env):
    g = ControlGraph()
    g.add("k", ConstantBlock([2.0]))
    g.add("u", FunctionBlock(lambda k, last: k + last, split_inputs=True))
    g.data("k", "u").data(ACTION, "u").data("u", ACTION)
    env = tiny_env([0.0])
    pol = g.compile(env=env)
    td = pol.wrap_env(env).rollout(4, pol)
    assert _trace(td, "action") == [2, 4, 6, 8]  # u_t = 2 + u_{t-1}, the last applied action


def test_batched_equals_unbatched(tiny_env):
    starts = torch.arange(12.0).reshape(3, 4) - 4
    pol = two_level().compile(state_dim=1, action_dim=1)
    env = tiny_env(starts, terminate_at=9, horizon=7)
    big = pol.wrap_env(env).rollout(15, pol, break_when_any_done=False)
    for i in range(3):
        for j in range(4):
            one_env = tiny_env(starts[i, j].reshape(1), terminate_at=9, horizon=7)
            one = pol.wrap_env(one_env).rollout(15, pol, break_when_any_done=False)
            for key in big.keys(True, True):
                if key[0] == "collector":
                    continue
                torch.testing.assert_close(big[key][i, j], one[key][0, 0], msg=f"{key} differs at env {(i, j)}")


def test_fused_transform_equals_stock_torchrl_transforms(tiny_env):
    """GraphEnvTransform gives the same rollout as InitTracker + RewardInterface + TensorDictPrimer."""
    from torchrl.envs.utils import check_env_specs

    pol = two_level().compile(state_dim=1, action_dim=1)
    env = tiny_env(torch.tensor([0.0, 3.0, 5.0]), terminate_at=8, horizon=6)
    fused, stock = pol.wrap_env(env, fused=True), pol.wrap_env(env, fused=False)
    check_env_specs(fused)
    check_env_specs(stock)
    a = fused.rollout(20, pol, break_when_any_done=False)
    b = stock.rollout(20, pol, break_when_any_done=False)
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        torch.testing.assert_close(a[key], b[key], msg=str(key))
