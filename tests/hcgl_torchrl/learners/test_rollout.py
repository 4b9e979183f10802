"""EpisodeRunner: the recorded wave against closed-form LQR returns (environment reward and a per-run
LinearReward), LinearReward's tile-index path against hand values, the per-wave reseeding that keeps
runs independent, and the input checks."""
import math

import pytest
import torch

from envs import LQREnv
from envs.ship_steering import ShipSteeringEnv
from hcgl_torchrl.features import GaussianRBF, Tiles
from hcgl_torchrl.learners import EpisodeRunner, LinearReward
from hcgl_torchrl.policies import GaussianPolicy

T, GAMMA = 5, 0.9
GAIN = torch.tensor([-1.0, -0.5], dtype=torch.float64)          # u = c_r x in run r


def _gain_policy(x):
    return GAIN.view(2, 1, 1) * x


def _geometric(a, n=T):
    return sum(a ** t for t in range(n))


def test_rollout_matches_the_closed_form_lqr_return():
    # x' = x + u = (1 + c) x from x0 = (10, 10), r = -x'x - u'u = -(1 + c^2) 200 (1 + c)^(2t):
    # c = -1 reaches 0 in one step (J = -400); c = -1/2 gives J = -250 sum_t (0.9 / 4)^t
    env = LQREnv([2, 3], dtype=torch.float64, seed=0, horizon=T, gamma=GAMMA)
    td = EpisodeRunner(env, _gain_policy).rollout()
    assert td.batch_size == (2, 3, T) and bool(td["mask"].all())
    disc = GAMMA ** torch.arange(T, dtype=torch.float64)
    J = (td["next", "reward"][..., 0] * disc).sum(-1)
    expected = torch.tensor([-400.0, -250.0 * _geometric(GAMMA / 4)], dtype=torch.float64)
    assert torch.allclose(J, expected.view(2, 1).expand(2, 3))
    assert not bool(td["next", "terminated"].any())
    assert td["next", "truncated"][..., 0].tolist() == [[[False] * (T - 1) + [True]] * 3] * 2
    assert torch.allclose(td["next", "observation"][1, :, -1], torch.full((3, 2), 10 * 0.5 ** T, dtype=torch.float64))
    # the learners' view of the same policy: episode returns with the runner's gamma
    data = EpisodeRunner(env, _gain_policy, gamma=GAMMA).run()
    assert torch.allclose(data.episodes["return"], expected.repeat_interleave(3))
    assert data.episodes["length"].tolist() == [T] * 6


def test_linear_reward_per_run_replaces_the_env_reward():
    # r = x' w_r on the state before the step: x_t = 10 (1 + c)^t (1, 1), so
    # J_r = 10 (w_r1 + w_r2) sum_t (0.9 (1 + c))^t
    w = torch.tensor([[1.0, 2.0], [0.5, -1.0]], dtype=torch.float64)
    env = LQREnv([2, 1], dtype=torch.float64, seed=0, horizon=T, gamma=GAMMA)
    data = EpisodeRunner(env, _gain_policy, gamma=GAMMA, reward=LinearReward(lambda x: x, w)).run()
    expected = torch.tensor([10 * 3.0 * 1.0, 10 * -0.5 * _geometric(GAMMA / 2)], dtype=torch.float64)
    assert torch.allclose(data.episodes["return"], expected)
    # on="next": phi of the state after the step, x_{t+1} = (1 + c) x_t
    data = EpisodeRunner(env, _gain_policy, gamma=GAMMA, reward=LinearReward(lambda x: x, w, on="next")).run()
    assert torch.allclose(data.episodes["return"], torch.tensor([0.0, 0.5 * expected[1]], dtype=torch.float64))


def test_linear_reward_gathers_the_active_tiles():
    # 2 x 2 tiles over [0, 1]^2, flat index 2 i + j; two tilings: the second shifted by half a tile
    one = Tiles([0, 0], [1, 1], [2, 2], output="index")
    w = torch.tensor([[1.0, 2.0, 3.0, 4.0], [10.0, 20.0, 30.0, 40.0]], dtype=torch.float64)
    x = torch.tensor([[[0.25, 0.75]], [[0.75, 0.25]]], dtype=torch.float64)         # [R = 2, E = 1, 2]
    r = LinearReward(one, w)(x, None, None)
    assert r.tolist() == [[[2.0]], [[30.0]]]                      # run 0: tile (0, 1); run 1: tile (1, 0)
    two = Tiles([0, 0], [1, 1], [2, 2], offsets=[[0.0, 0.0], [0.5, 0.5]], output="index")
    w2 = torch.arange(1.0, 9.0, dtype=torch.float64).unsqueeze(0)                # the same for every run
    r2 = LinearReward(two, w2)(x, None, None)
    # second tiling: (x - 0.25) / 0.5 -> tiles (0, 1) and (1, 0), i.e. flat 4 + 1 and 4 + 2
    assert r2.tolist() == [[[2.0 + 6.0]], [[3.0 + 7.0]]]
    dense = Tiles([0, 0], [1, 1], [2, 2], offsets=[[0.0, 0.0], [0.5, 0.5]])
    assert torch.allclose(LinearReward(dense, w2)(x, None, None), r2)


def _ship_actions(turn_first: bool, seed):
    """From the field's corner ``(0, 0)`` heading along ``y = 0``: run 0 turns left at full rudder (into
    the field: it lasts the whole horizon) or right (out of the field across ``y = 0`` within a few
    steps); run 1 always turns right.  Returns run 0's episode lengths in the first wave and run 1's
    explored actions in the second."""
    env = ShipSteeringEnv([2, 3], preset="difficult", horizon=60, seed=0)
    f = GaussianRBF.generate([2, 2, 2, 1], env.state_low, env.state_high)
    gain = torch.tensor([10.0 if turn_first else -10.0, 10.0], dtype=torch.float64)
    W = gain.view(2, 1, 1).expand(2, f.n_features, 1)
    pol = GaussianPolicy(4, 1, std=0.05, n_runs=2, features=f, n_features=f.n_features, weights=W, seed=3)
    runner = EpisodeRunner(env, pol, seed=seed)
    first = runner.rollout()
    second = runner.rollout()
    return first["mask"][0].sum(-1), second["action"][1, :, :2, 0]


def test_reseeding_keeps_a_run_independent_of_the_others():
    long0, a = _ship_actions(False, seed=11)
    short0, b = _ship_actions(True, seed=11)
    assert int(long0.min()) == 60 and int(short0.max()) < 10      # run 0's episodes really differ
    assert torch.equal(a, b)                                     # run 1's second wave does not see it
    # without the reseeding the policy's stream runs on: the first wave's length shifts run 1's noise
    _, c = _ship_actions(False, seed=None)
    _, d = _ship_actions(True, seed=None)
    assert not torch.equal(c, d)


def test_bad_arguments_are_refused():
    env = LQREnv([2, 1], dtype=torch.float64, seed=0, horizon=T)
    with pytest.raises(ValueError, match="batch_size"):
        EpisodeRunner(LQREnv([2], dtype=torch.float64, horizon=T), _gain_policy)
    with pytest.raises(ValueError, match="reward must be callable"):
        EpisodeRunner(env, _gain_policy, reward=1.0)
    with pytest.raises(ValueError, match="no torch.Generator"):
        EpisodeRunner(env, _gain_policy, seed=0)
    with pytest.raises(ValueError, match=r"weights \[R, 4\]"):
        LinearReward(Tiles([0, 0], [1, 1], [2, 2]), torch.ones(2, 3))
    with pytest.raises(ValueError, match="finite"):
        LinearReward(lambda x: x, torch.tensor([[math.nan, 1.0]]))
    with pytest.raises(ValueError, match="for 3 runs"):
        EpisodeRunner(env, _gain_policy, reward=LinearReward(lambda x: x, torch.ones(3, 2))).run()


def test_the_docs_example_runs():
    # docs/learners.md, "Standalone rollouts": the example runs as written; the returns rise
    import contextlib
    import io
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[3] / "docs" / "learners.md").read_text()
    section = doc[doc.index("## Standalone rollouts"):]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/learners.md", "exec"), {})
    lines = out.getvalue().splitlines()
    J = [sum(eval(line.split(" ", 1)[1])) / 4 for line in lines[:5]]
    assert all(b > a for a, b in zip(J, J[1:])) and -270 < J[0] < -250, J
    assert lines[5] == "torch.Size([4, 50, 20, 2]) True"
