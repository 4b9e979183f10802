"""ValueLearner, the base of the value learners: docs/value.md's example learner runs as written and
prints the hand-computed values; the base's loop, checks and state plumbing on it and on DQN /
Q(lambda)."""
import contextlib
import io
import re
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from hcgl_torchrl.induced import InducedData
from hcgl_torchrl.value import (DQNLearner, EpsilonGreedyModule, QLambdaConfig, QLambdaLearner, StepDecay,
                                ValueLearner)
from value_helpers import induced, transitions

DOC = (Path(__file__).resolve().parents[3] / "docs" / "value.md").read_text()


def _doc_example() -> tuple[dict, str]:
    start = DOC.index("## Structure: the `ValueLearner` base")
    section = DOC[start:DOC.index("\n## ", start + 1)]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "docs/value.md: the ValueLearner section must hold exactly one python block"
    ns, out = {"__name__": "value_doc_example"}, io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0], "docs/value.md example", "exec"), ns)
    fences = section.split("```")        # text, python block, text, the printed block, text
    assert len(fences) == 5 and fences[3].startswith("\n"), "docs/value.md: the example's output block is missing"
    return ns, out.getvalue(), fences[3][1:]


def test_doc_example_prints_the_hand_computed_table():
    ns, out, printed = _doc_example()
    assert out == printed                                      # the page shows what the code prints
    # zero table, gamma 0.9, lr 0.5: run 0 (x0,u1,r=1,x1) delta = 1 + 0.9 * max Q(x1) = 1, (x1,u0,r=2,end)
    # delta = 2; run 1 (x0,u1,r=-3,end) delta = -3; |delta| mean = 2; epsilon 0.25 (constant)
    W = torch.zeros(2, 3, 2)
    W[0, 0, 1], W[0, 1, 0], W[1, 0, 1] = 0.5 * 1, 0.5 * 2, 0.5 * -3
    assert torch.equal(ns["learner"].qnet.weight.detach(), W)
    assert ns["explore"].t.tolist() == [2, 1]                  # decisions of each run
    assert out.splitlines()[0] == str({"td_error": 2.0, "updates": 1, "exploration": 0.25})


def _doc_batch(ns, episode_runs=(0,)):
    return InducedData("C", ns["tr"].clone(), TensorDict({"run": torch.tensor(list(episode_runs))},
                                                         [len(episode_runs)]))


def test_loop_skips_empty_batches_and_steps_exploration_by_the_schedules_unit():
    ns, _, _ = _doc_example()
    explore = EpsilonGreedyModule(StepDecay(value=0.5, factor=2.0, every=1, delay=1, unit="episodes"), n_runs=2)
    L = ns["TabularQ"](3, 2, n_runs=2, exploration=explore)
    empty = InducedData("C", ns["tr"][:0], TensorDict({"run": torch.zeros(0, dtype=torch.long)}, [0]))
    assert L.observe(empty) is None and L.n_updates == 0 and explore.t.tolist() == [0, 0]
    stats = L.observe(_doc_batch(ns, episode_runs=(0, 0, 1)))
    # episodes per run [2, 1]: eps = 0.5 / 2^(t - 1) -> [0.25, 0.5], mean 0.375
    assert explore.t.tolist() == [2, 1] and stats["exploration"] == pytest.approx(0.375)


def test_greedy_default_has_no_exploration_statistic():
    ns, _, _ = _doc_example()
    L = ns["TabularQ"](3, 2, n_runs=2)
    assert "exploration" not in L.observe(_doc_batch(ns))
    assert L.policy.exploration is L.exploration and L.policy.qnet is L.qnet


def test_settings_and_sizes_are_checked():
    ns, _, _ = _doc_example()
    T, Cfg = ns["TabularQ"], ns["TabularQConfig"]
    assert T(3, 2, lr=0.1).cfg == Cfg(gamma=0.9, lr=0.1)
    assert T(3, 2, config=Cfg(gamma=0.5), lr=0.1).cfg == Cfg(gamma=0.5, lr=0.1)
    with pytest.raises(TypeError, match=r"TabularQ: unknown setting\(s\) \['alpha'\]; the fields of TabularQConfig"):
        T(3, 2, alpha=0.1)
    with pytest.raises(TypeError, match="config must be a TabularQConfig, got QLambdaConfig"):
        T(3, 2, config=QLambdaConfig())
    with pytest.raises(ValueError, match="TabularQ: n_runs must be a positive int, got 0"):
        T(3, 2, n_runs=0)
    with pytest.raises(ValueError, match="QLambdaLearner: n_envs must be a positive int, got 2.0"):
        QLambdaLearner(3, 2, n_envs=2.0)
    with pytest.raises(ValueError, match=r"QLambdaConfig.gamma must be in \[0, 1\], got 1.5"):
        QLambdaLearner(3, 2, gamma=1.5)
    with pytest.raises(ValueError, match="DQNConfig.target must be one of"):
        DQNLearner(3, 2, target="smdb")


def test_bad_transitions_name_the_learner_and_block():
    ns, _, _ = _doc_example()
    L = ns["TabularQ"](3, 2, n_runs=1)
    with pytest.raises(ValueError, match=r"TabularQ of block 'C': transitions of runs 0..1 but the learner was "
                                         r"built for n_runs=1"):
        L.observe(_doc_batch(ns))
    eye = torch.eye(3)
    bad_action = induced(transitions(eye[[0]], [2], [0.0], eye[[1]]))
    with pytest.raises(ValueError, match=r"TabularQ of block 'C': action indices must lie in \[0, 2\); got 2..2"):
        L.observe(bad_action)
    with pytest.raises(ValueError, match=r"DQNLearner of block 'C': action indices must lie in \[0, 2\)"):
        DQNLearner(3, 2, hidden=(4,), initial_size=4, max_size=8).observe(bad_action)
    Q = QLambdaLearner(3, 3, n_envs=1)
    with pytest.raises(ValueError, match=r"QLambdaLearner of block 'C': transitions of environments 0..1 but the "
                                         r"learner keeps traces for n_envs=1"):
        Q.observe(induced(transitions(eye[[0, 1]], [0, 1], [0.0, 1.0], eye[[1, 2]], env=[0, 1])))


def test_state_dict_round_trip_and_foreign_states_are_refused():
    ns, _, _ = _doc_example()
    T = ns["TabularQ"]
    A = T(3, 2, n_runs=2, exploration=EpsilonGreedyModule(0.25, n_runs=2, seed=3))
    A.observe(_doc_batch(ns))
    state = A.state_dict()
    assert state["learner"] == "TabularQ" and state["exploration"]["t"].tolist() == [2, 1]
    B = T(3, 2, n_runs=2, exploration=EpsilonGreedyModule(0.25, n_runs=2, seed=4))
    B.load_state_dict(state)
    assert torch.equal(B.qnet.weight, A.qnet.weight) and B.n_updates == 1 and B.exploration.t.tolist() == [2, 1]
    x = torch.eye(3)[[0, 1, 2]].expand(2, 3, 3)
    assert torch.equal(A.policy(x), B.policy(x))               # the generator state travelled too
    with pytest.raises(ValueError, match="QLambdaLearner.load_state_dict: the state was saved by a TabularQ"):
        QLambdaLearner(3, 2, n_runs=2).load_state_dict(state)
    with pytest.raises(ValueError, match="TabularQ.load_state_dict: the state has no entry 'n_updates'"):
        B.load_state_dict({k: v for k, v in state.items() if k != "n_updates"})


def test_q_lambda_state_dict_continues_identically():
    eye = torch.eye(3)
    first = induced(transitions(eye[[0]], [1], [1.0], eye[[1]], n_steps=[2], t=[0]))
    second = induced(transitions(eye[[1]], [0], [2.0], eye[[2]], n_steps=[3], terminated=[1], t=[5]))
    A = QLambdaLearner(3, 2, gamma=0.9, lam=0.5, lr=0.1)
    A.observe(first)
    B = QLambdaLearner(3, 2, gamma=0.9, lam=0.5, lr=0.1)
    B.load_state_dict(A.state_dict())
    for L in (A, B):
        L.observe(second)
    # the trace of (x0, u1) carried over: the same weights as test_chain's hand trace of this episode
    expected = torch.tensor([[0.0, 0.1 * 1 + 0.1 * 2 * 0.5 * 0.9 ** 2], [0.1 * 2, 0.0], [0.0, 0.0]])
    torch.testing.assert_close(B.qnet.weight[0].detach(), expected)
    assert torch.equal(A.qnet.weight, B.qnet.weight)


def test_both_learners_stand_on_the_base():
    assert issubclass(DQNLearner, ValueLearner) and issubclass(QLambdaLearner, ValueLearner)
    for cls in (DQNLearner, QLambdaLearner):
        assert "observe" not in vars(cls) and "state_dict" not in vars(cls)   # the loop and plumbing are shared
