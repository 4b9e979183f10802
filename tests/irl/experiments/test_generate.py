"""python -m irl.experiments.generate: the experts' rollouts are stepped on plain tensors and equal
TorchRL's env.rollout on the same draws; the files it writes for irl.cli's known-parameter flags."""
import json

import pytest
import torch

from irl.experiments.generate import expert_distribution, expert_rollouts


@pytest.mark.parametrize("name,kw", [("lqr", {"dim": 2}), ("lqr", {"dim": 3, "action_std": 0.1}),
                                     ("nls", {"action_std": 0.2})])
def test_tensor_rollouts_equal_env_rollout(name, kw):
    """Every key of env.rollout's TensorDict (states, actions, rewards, step counters, done flags, next
    values), same dtypes and shapes, to 1e-12 (the same seeds: start states, dynamics noise and action
    noise are the same draws)."""
    fast, th_a = expert_rollouts(name, 6, seed=3, **kw)
    ref, th_b = expert_rollouts(name, 6, seed=3, via_env=True, **kw)
    assert torch.equal(th_a, th_b) and fast.batch_size == ref.batch_size
    keys = set(ref.keys(True, True))
    assert set(fast.keys(True, True)) == keys
    for k in keys:
        assert fast[k].dtype == ref[k].dtype and fast[k].shape == ref[k].shape, k
        if ref[k].is_floating_point():
            torch.testing.assert_close(fast[k], ref[k], rtol=0, atol=1e-12)
        else:
            assert torch.equal(fast[k], ref[k]), k
    assert bool(fast["next", "truncated"][..., -1, :].all()) and not bool(fast["next", "done"][..., :-1, :].any())


def test_generate_writes_the_experts_distribution(tmp_path):
    """experts.json holds mean (the Riccati gains of omega*), cov = spread I and each trajectory's theta
    (those expert_rollouts drew); expert_gain.json the mean."""
    from irl.experiments import generate
    from irl.experiments.lqr import expert_gains

    assert generate.main(["lqr", "--n", "7", "--omega", "0.6", "0.4", "--spread", "2e-3", "--seed", "1",
                          "--out", str(tmp_path)]) == 0
    known = json.loads((tmp_path / "experts.json").read_text())
    mu = expert_gains(2, [0.6, 0.4], 0.9)
    assert known["mean"] == mu.tolist() == json.loads((tmp_path / "expert_gain.json").read_text())["theta"]
    assert known["cov"] == [[2e-3, 0.0], [0.0, 2e-3]]
    _, theta = expert_rollouts("lqr", 7, seed=1, omega=[0.6, 0.4], spread=2e-3)
    assert known["theta"] == theta.tolist()
    assert torch.equal(expert_distribution("lqr", 2, [0.6, 0.4], 2e-3)[0], mu)
