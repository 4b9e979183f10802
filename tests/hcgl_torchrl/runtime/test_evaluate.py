"""runtime.evaluate: the episodes behind a checkpoint's J and L, on the tiny env whose episodes are
known in advance.

Action 1 every step, terminated once x' >= 5, reward x', gamma 1: an environment starting at x0
plays episodes of length 5 - x0 with return (x0 + 1) + ... + 5, one after the other.  Run 0 starts at
[0, 3, 2]: lengths 5 / 2 / 3, returns 15 / 9 / 12.  Its first 5 episodes in start order are those
starting at step 0 (envs 0, 1, 2), step 2 (env 1) and step 3 (env 2): lengths [5, 2, 3, 2, 3],
returns [15, 9, 12, 9, 12].  Run 1 starts at [4, 4, 4]: every episode lasts 1 step, return 5.
"""
import json

import pytest
import torch

from hcgl_torchrl import ACTION, STATE, ControlBlock, ControlGraph
from hcgl_torchrl.runtime.evaluate import describe_episodes, evaluate_checkpoint, main
from hcgl_torchrl.runtime.outputs import RunDir


class One(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.in_dim, self.out_dim = 1, 1
        self.register_buffer("device_tag", torch.zeros(0))

    def forward(self, x):
        return torch.ones_like(x)


def _run_dir(tmp_path, tiny_env, epoch=3):
    env = tiny_env([[0.0, 3.0, 2.0], [4.0, 4.0, 4.0]], terminate_at=5.0)
    env.gamma = 1.0
    g = ControlGraph()
    g.add("C", ControlBlock(One()))
    g.data(STATE, "C").data("C", ACTION)
    out = RunDir(tmp_path)
    out.save_checkpoint({"epoch": epoch, "agent": g.compile(env=env), "env": env, "history": [],
                         "env_steps": 0, "wall_s": 0.0})
    out.write_text("config.yaml", "trainer:\n  steps_per_batch: 2\n")
    return tmp_path


def test_describe_episodes_by_hand():
    d = describe_episodes([15, 9, 12, 9, 12], [5, 2, 3, 2, 3], horizon=5)
    assert d == {"episodes": 5, "J": 57 / 5, "L": 3.0, "L_quartiles": [2, 3, 3], "at_horizon": 1,
                 "share_at_horizon": 0.2, "L_of_the_others": 2.5}
    assert "at_horizon" not in describe_episodes([1.0], [4], horizon=None)
    with pytest.raises(ValueError, match="as many returns as lengths"):
        describe_episodes([1.0, 2.0], [3], horizon=None)


def test_evaluate_checkpoint_by_hand(tmp_path, tiny_env):
    res = evaluate_checkpoint(_run_dir(tmp_path, tiny_env), epoch=3, episodes=5, horizon=5)
    assert [r["run"] for r in res] == [0, 1] and all(r["epoch"] == 3 for r in res)
    assert res[0]["J"] == pytest.approx(57 / 5) and res[0]["L"] == 3.0
    assert res[0]["L_quartiles"] == [2, 3, 3] and res[0]["at_horizon"] == 1 and res[0]["L_of_the_others"] == 2.5
    assert res[1]["J"] == pytest.approx(5.0) and res[1]["L"] == 1.0 and res[1]["at_horizon"] == 0


def test_cli_and_bad_epoch(tmp_path, tiny_env, capsys):
    d = _run_dir(tmp_path, tiny_env)
    main([str(d), "--episodes", "3", "--horizon", "5", "--out", str(tmp_path / "dist.json")])  # the last checkpoint
    res = json.loads((tmp_path / "dist.json").read_text())
    assert res[0]["L"] == pytest.approx(10 / 3) and res[0]["J"] == pytest.approx(12.0)   # envs 0, 1, 2 at step 0
    assert json.loads(capsys.readouterr().out) == res
    with pytest.raises(FileNotFoundError, match="no checkpoint for epoch 7 .* epoch_0003"):
        evaluate_checkpoint(d, epoch=7)
