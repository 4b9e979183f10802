"""DQN / Double-DQN targets of the learner (TorchRL DQNLoss) equal hand-computed values."""
import pytest
import torch

from hcgl_torchrl.value import DQNLearner
from hcgl_torchrl.value.transitions import to_replay
from value_helpers import transitions

# linear Q-networks on one-hot states (no hidden layer): Q(s, .) is row s of W
ONLINE = [[100.0, 100.0, 100.0], [1.0, 5.0, 2.0], [3.0, 1.0, 0.0]]   # every transition starts in s0
TARGET = [[0.0, 0.0, 0.0], [4.0, 0.5, 3.0], [2.0, 6.0, 1.0]]
# online argmax: s1 -> 1, s2 -> 0; target max: s1 -> 4 (a0), s2 -> 6 (a1)
BATCH = dict(  # reward, next state, N, terminated, truncated, local_terminal
    reward=[1.0, 2.0, -1.0, 0.5, 1.0], next_state=[1, 2, 1, 2, 1], n_steps=[1, 3, 2, 1, 2],
    terminated=[0, 0, 1, 0, 0], truncated=[0, 0, 0, 1, 0], local_terminal=[0, 0, 0, 0, 1])
G = 0.5
EXPECTED = {  # (double, target mode, local_terminal mode) -> targets, by hand
    (False, "smdp", "absorbing"): [1 + G * 4, 2 + G ** 3 * 6, -1, 0.5 + G * 6, 1],
    (True, "smdp", "absorbing"): [1 + G * 0.5, 2 + G ** 3 * 2, -1, 0.5 + G * 2, 1],
    (False, "smdp", "truncation"): [1 + G * 4, 2 + G ** 3 * 6, -1, 0.5 + G * 6, 1 + G ** 2 * 4],
    (True, "smdp", "truncation"): [1 + G * 0.5, 2 + G ** 3 * 2, -1, 0.5 + G * 2, 1 + G ** 2 * 0.5],
    (False, "mdp", "absorbing"): [1 + G * 4, 2 + G * 6, -1, 0.5 + G * 6, 1],
    (True, "mdp", "absorbing"): [1 + G * 0.5, 2 + G * 2, -1, 0.5 + G * 2, 1],
}


def _set_linear(learner, online, target):
    with torch.no_grad():
        learner.qnet.weights[0].copy_(torch.tensor(online).unsqueeze(0))
        learner.qnet.biases[0].zero_()
        tp = learner.loss_module.target_value_network_params.flatten_keys(".")
        for k in tp.keys():
            v = torch.tensor(target).unsqueeze(0) if k.endswith("weights.0") else 0.0
            tp[k].data.copy_(v if torch.is_tensor(v) else torch.zeros_like(tp[k]))


@pytest.mark.parametrize("double, target, local", list(EXPECTED))
def test_targets_by_hand(double, target, local):
    L = DQNLearner(3, 3, hidden=(), gamma=G, double=double, target=target, local_terminal=local,
                   batch_size=5, initial_size=5, max_size=5)
    _set_linear(L, ONLINE, TARGET)
    eye = torch.eye(3)
    tr = transitions(eye[[0] * 5], [0, 1, 2, 0, 1], BATCH["reward"], eye[BATCH["next_state"]],
                     n_steps=BATCH["n_steps"], terminated=BATCH["terminated"], truncated=BATCH["truncated"],
                     local_terminal=BATCH["local_terminal"])
    batch = to_replay(tr, 3, target, local).unsqueeze(0)          # [R=1, B=5]
    L.loss_module(batch)
    # DQNLoss writes td_error = (Q_online(x, u) - y)^2 and Q_online(s0, .) = 100 > y: y = 100 - sqrt(td_error)
    y = 100 - batch["td_error"].squeeze(-1).sqrt()
    torch.testing.assert_close(y[0], torch.tensor(EXPECTED[(double, target, local)]), atol=1e-4, rtol=0)


def test_smdp_rows_carry_n_steps_and_flags():
    eye = torch.eye(3)
    tr = transitions(eye[[0, 1]], [2, 0], [1.0, 2.0], eye[[1, 2]], n_steps=[4, 7], terminated=[0, 1],
                     truncated=[1, 0], local_terminal=[0, 0])
    rows = to_replay(tr, 3, "smdp", "absorbing")
    assert rows["steps_to_next_obs"].squeeze(-1).tolist() == [4, 7]
    assert rows["action"].tolist() == [2, 0] and rows["action"].dtype == torch.long
    assert rows["next", "terminated"].squeeze(-1).tolist() == [False, True]
    assert rows["next", "done"].squeeze(-1).tolist() == [True, True]
    assert "steps_to_next_obs" not in to_replay(tr, 3, "mdp").keys()


def test_bad_actions_are_rejected():
    eye = torch.eye(3)
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        to_replay(transitions(eye[[0]], [5], [0.0], eye[[1]]), 3)


def test_hard_update_every_k_steps():
    L = DQNLearner(3, 2, hidden=(), batch_size=2, initial_size=2, max_size=8, target_update=3, lr=0.1,
                   optimizer="sgd")
    eye = torch.eye(3)
    L.buffer.extend(to_replay(transitions(eye[[0, 1, 2]], [0, 1, 0], [1.0, -1.0, 2.0], eye[[1, 2, 0]]), 2))
    tp = L.loss_module.target_value_network_params.flatten_keys(".")
    key = next(k for k in tp.keys() if k.endswith("weights.0"))
    same = []
    for _ in range(7):
        L.update(1)
        same.append(bool(torch.equal(tp[key], L.qnet.weights[0])))
    assert same == [False, False, True, False, False, True, False]
