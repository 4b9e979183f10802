"""Event alarms of function blocks and the unit delay, on hand-written traces of the tiny env
(x_{t+1} = x_t + u_t, r_{t+1} = x_{t+1}; with u = 1 from x_0 = 0, x_t = t and r_t = t)."""
import pytest
import torch

from hcgl_torchrl import (ACTION, REWARD, STATE, ConstantBlock, ControlBlock, ControlGraph, DelayBlock,
                          FunctionBlock, RewardAccumulator, SelectorBlock)


class Keep:
    def __init__(self):
        self.data = []

    def observe(self, data):
        self.data.append(data)


def _trace(td, key, env=(0,)):
    return td[key][(0, *env, slice(None))].squeeze(-1).tolist()   # run 0 of the [1, E] mapped env


def event_graph(learner=None):
    """ev raises an alarm where x % 3 == 2; C_H (10 * x) decides on it; acc sums rewards between."""
    g = ControlGraph()
    g.add("ev", FunctionBlock(lambda x: x, alarm=lambda x: x % 3 == 2))
    g.add("C_H", ControlBlock(lambda x: 10 * x, learner=learner))
    g.add("one", ConstantBlock([1.0]))
    g.add("acc", RewardAccumulator("sum"))
    g.data(STATE, "ev").data("ev", "C_H").data("one", ACTION)
    g.alarm("ev", "C_H").data(REWARD, "acc").alarm("ev", "acc").reward("acc", "C_H")
    return g


def test_event_alarm_trace(tiny_env):
    env = tiny_env([0.0])
    pol = event_graph(Keep()).compile(env=env)
    td = pol.wrap_env(env).rollout(10, pol)
    assert _trace(td, "observation") == list(range(10))
    # raised in the cycle where the predicate holds (t = 2, 5, 8) ...
    assert _trace(td, ("next", "hcgl", "ev", "alarm")) == [0, 0, 1, 0, 0, 1, 0, 0, 1, 0]
    # ... and seen by its consumers one cycle later: C_H decides at t = 0 (is_init), 3, 6, 9
    assert _trace(td, ("hcgl", "C_H", "decision")) == [1, 0, 0, 1, 0, 0, 1, 0, 0, 1]
    assert _trace(td, ("hcgl", "C_H", "out")) == [0, 0, 0, 30, 30, 30, 60, 60, 60, 90]
    # the accumulator restarts on the same alarm: r_1+r_2+r_3 = 6 closes C_H's first decision at t = 3
    assert _trace(td, ("hcgl", "acc", "out")) == [0, 1, 3, 6, 4, 9, 15, 7, 15, 24]


def test_event_alarm_drives_induced_transitions(tiny_env):
    env = tiny_env([0.0])
    pol = event_graph(Keep()).compile(env=env)
    batch = pol.wrap_env(env).rollout(10, pol)
    tr = pol.induced(batch)["C_H"].transitions
    # decisions at 0, 3, 6, 9: the first three are complete, each 3 env steps long
    assert tr["state"].squeeze(-1).tolist() == [0, 3, 6]
    assert tr["action"].squeeze(-1).tolist() == [0, 30, 60]
    assert tr["reward"].squeeze(-1).tolist() == [1 + 2 + 3, 4 + 5 + 6, 7 + 8 + 9]
    assert tr["next_state"].squeeze(-1).tolist() == [3, 6, 9]
    assert tr["n_steps"].tolist() == [3, 3, 3]
    assert not tr["local_terminal"].any()  # an event ends no induced episode of the consumer


def test_event_alarm_is_silent_in_an_inactive_chain(tiny_env):
    """idx = (x >= 3): chain 1's event block exists only from t = 3 on."""
    g = ControlGraph()
    g.add("idx", FunctionBlock(lambda x: (x >= 3).float()))
    g.add("a", FunctionBlock(lambda s: torch.ones_like(s), alarm=lambda s: s >= 0))
    g.add("b", FunctionBlock(lambda s: torch.ones_like(s), alarm=lambda s: s >= 0))
    g.add("sel", SelectorBlock([["a"], ["b"]]))
    g.data(STATE, "idx").data("idx", "sel").data(STATE, "sel").data("sel", ACTION)
    env = tiny_env([0.0])
    pol = g.compile(env=env)
    td = pol.wrap_env(env).rollout(6, pol)
    assert _trace(td, ("next", "hcgl", "a", "alarm")) == [1, 1, 1, 0, 0, 0]
    assert _trace(td, ("next", "hcgl", "b", "alarm")) == [0, 0, 0, 1, 1, 1]


def test_event_alarm_predicate_shape_error(tiny_env):
    g = ControlGraph()
    g.add("ev", FunctionBlock(lambda x: x, alarm=lambda x: torch.ones(3, 3, dtype=torch.bool)))
    g.add("C", ControlBlock(lambda x: x)).data(STATE, "ev").data("ev", "C").data("C", ACTION).alarm("ev", "C")
    env = tiny_env([0.0])
    pol = g.compile(env=env)
    with pytest.raises(RuntimeError, match=r"block 'ev' \(FunctionBlock <lambda>\) raised ValueError: FunctionBlock "
                                           r"'ev': its alarm predicate returned shape \[3, 3\]") as info:
        pol.wrap_env(env).rollout(2, pol)
    assert isinstance(info.value.__cause__, ValueError)


def test_delay_closes_a_loop(tiny_env):
    """A first-order filter y_t = 0.5 y_{t-1} + x_t, its feedback through a unit delay."""
    g = ControlGraph()
    g.add("f", FunctionBlock(lambda x, y_prev: 0.5 * y_prev + x, split_inputs=True))
    g.add("z", DelayBlock(in_dim=1))
    g.add("one", ConstantBlock([1.0]))
    g.data(STATE, "f").data("z", "f").data("f", "z").data("one", ACTION)
    env = tiny_env([0.0, 10.0], terminate_at=12)
    pol = g.compile(env=env)
    td = pol.wrap_env(env).rollout(6, pol, break_when_any_done=False)
    y, ys = 0.0, []
    for x in range(6):
        y = 0.5 * y + x
        ys.append(y)
    assert _trace(td, ("hcgl", "f", "out")) == pytest.approx(ys)
    assert _trace(td, ("hcgl", "z", "out")) == pytest.approx([0.0] + ys[:-1])
    # env 1: 10, 11, then terminates on 12 and restarts at 10: the delay restarts from zero there
    assert _trace(td, "observation", (1,)) == [10, 11, 10, 11, 10, 11]
    assert _trace(td, ("hcgl", "f", "out"), (1,)) == pytest.approx([10, 16, 10, 16, 10, 16])


def test_delay_without_size_in_a_loop_is_refused():
    g = ControlGraph()
    g.add("f", FunctionBlock(lambda x, y: x + y, split_inputs=True)).add("z", DelayBlock())
    g.data(STATE, "f").data("z", "f").data("f", "z").data("f", ACTION)
    with pytest.raises(Exception, match=r"DelayBlock\(in_dim=\.\.\.\)"):
        g.compile(state_dim=1, action_dim=1)
