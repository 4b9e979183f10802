"""irl.data: dense trajectories from memory, from flat transitions and from train.py's replay-buffer
folders; every bad input is a DemonstrationError naming the key / trajectory / step."""
import pytest
import torch
from tensordict import TensorDict

from irl import DemoKeys, DemonstrationError, Demonstrations
from irl_helpers import lqr_rollout, save_buffer


def _flat(rows):
    """Flat transitions from (run, env, t, obs, done) rows: action = 10 * obs, next = obs + 1."""
    run, env, t, obs, done = (torch.tensor([r[i] for r in rows]) for i in range(5))
    obs = obs.double().unsqueeze(-1)
    return TensorDict({"run": run.unsqueeze(-1), "env": env.unsqueeze(-1), "t": t.unsqueeze(-1), "observation": obs,
                       "action": 10 * obs, "next": {"observation": obs + 1, "done": done.bool().unsqueeze(-1)}},
                      batch_size=[len(rows)])


def test_from_flat_groups_streams_and_cuts_episodes():
    rows = [  # interleaved (run, env) streams; times in stored order within each stream
        (0, 0, 0, 1, 0), (1, 0, 0, 5, 0), (0, 0, 1, 2, 1), (1, 0, 1, 6, 0), (0, 0, 0, 3, 0), (1, 0, 2, 7, 1),
        (0, 0, 1, 4, 0),                      # run 0: second episode never ends -> dropped
        (0, 1, 3, 9, 0), (0, 1, 4, 8, 1),     # (0, 1): starts at t = 3 -> dropped
    ]
    d = Demonstrations.from_flat(_flat(rows))
    assert d.n_trajectories == 2 and d.horizon == 3 and d.n_dropped == 2
    torch.testing.assert_close(d.observation[..., 0], torch.tensor([[1.0, 2.0, 0.0], [5.0, 6.0, 7.0]], dtype=torch.float64))
    assert d.mask.tolist() == [[True, True, False], [True, True, True]]
    torch.testing.assert_close(d.action, 10 * d.observation)
    torch.testing.assert_close(d.next_observation[d.mask], d.observation[d.mask] + 1)
    assert d.extra["run"].tolist() == [0, 1]


def test_buffer_round_trip_equals_the_rollout(tmp_path):
    theta = torch.tensor([[-0.5, -0.6], [-0.4, -0.7], [-0.55, -0.65]], dtype=torch.float64)
    td = lqr_rollout(theta, T=7)
    d = Demonstrations.from_buffer(save_buffer(td, tmp_path))
    assert d.n_trajectories == 3 and d.horizon == 7 and bool(d.mask.all())
    torch.testing.assert_close(d.observation, td["observation"][0])
    torch.testing.assert_close(d.action, td["action"][0])
    torch.testing.assert_close(d.next_observation, td["next", "observation"][0])



def test_a_damaged_buffer_is_refused_by_name_and_left_as_is(tmp_path):
    """from_buffer checks the folder first (hcgl_torchrl.io.transitions): a truncated memmap is a
    DemonstrationError naming the file and both sizes, and nothing is rewritten."""
    folder = save_buffer(lqr_rollout(torch.full((2, 2), -0.5, dtype=torch.float64), T=3), tmp_path)
    f = folder / "storage" / "action.memmap"
    full = f.stat().st_size                                  # 6 rows x 2 float64 = 96 bytes
    f.write_bytes(f.read_bytes()[:40])
    with pytest.raises(DemonstrationError, match=rf"storage/action\.memmap: 40 bytes, expected {full} \(key 'action'"):
        Demonstrations.from_buffer(folder)
    assert full == 96 and f.stat().st_size == 40


def test_a_plain_rb_dumps_folder_loads_with_a_note(tmp_path):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from hcgl_torchrl.io import UncheckedBufferWarning

    rows = [(0, 0, 0, 1, 0), (0, 0, 1, 2, 1), (0, 1, 0, 5, 1)]
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(8))
    rb.extend(_flat(rows))
    rb.dumps(tmp_path / "mine")                              # no checksums.json
    with pytest.warns(UncheckedBufferWarning, match="content not verified by checksum"):
        d = Demonstrations.from_buffer(tmp_path / "mine")
    assert d.n_trajectories == 2 and d.lengths.tolist() == [2, 1]
    torch.testing.assert_close(d.observation[..., 0], torch.tensor([[1.0, 2.0], [5.0, 0.0]], dtype=torch.float64))

def test_tensordict_round_trip_and_renamed_keys():
    obs = torch.randn(4, 6, 2, dtype=torch.float64)
    td = TensorDict({"s": obs, "a": obs[..., :1], "next": {"s": obs + 1}}, batch_size=[4, 6])
    d = Demonstrations.from_tensordict(td, {"observation": "s", "action": "a", "next_observation": ["next", "s"]})
    back = Demonstrations.from_tensordict(d.to_tensordict())
    torch.testing.assert_close(back.observation, obs)
    assert back.action_dim == 1 and DemoKeys.of(None).next_observation == ("next", "observation")


def test_missing_keys_name_them(tmp_path):
    td = lqr_rollout(torch.full((2, 2), -0.5, dtype=torch.float64), T=3).exclude("action")
    with pytest.raises(DemonstrationError, match=r"missing key\(s\) \['action'\].*DemoKeys"):
        Demonstrations.from_buffer(save_buffer(td, tmp_path))
    with pytest.raises(DemonstrationError, match="not a saved replay buffer"):
        Demonstrations.from_buffer(tmp_path / "nowhere")


def test_nan_is_located():
    obs = torch.zeros(3, 5, 2, dtype=torch.float64)
    obs[2, 4, 1] = float("nan")
    with pytest.raises(DemonstrationError, match=r"observation is NaN or infinite at trajectory 2, step 4"):
        Demonstrations(obs, obs[..., :1], obs)
    mask = torch.ones(3, 5, dtype=torch.bool)
    mask[2, 4] = False                                   # a padded step may hold anything
    assert Demonstrations(obs, obs[..., :1], torch.zeros_like(obs), mask).n_trajectories == 3


def test_shape_errors():
    with pytest.raises(DemonstrationError, match=r"must be \[N, T, d\]"):
        Demonstrations(torch.zeros(5, 2), torch.zeros(5, 1), torch.zeros(5, 2))
    with pytest.raises(DemonstrationError, match="shapes disagree"):
        Demonstrations(torch.zeros(2, 5, 2), torch.zeros(2, 4, 1), torch.zeros(2, 5, 2))
    with pytest.raises(DemonstrationError, match="trajectory 1 has no valid step"):
        Demonstrations(torch.zeros(2, 3, 1), torch.zeros(2, 3, 1), torch.zeros(2, 3, 1),
                       torch.tensor([[True, True, False], [False, False, False]]))
