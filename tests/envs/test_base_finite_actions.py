"""Non-finite actions on every environment: a NaN or inf action is refused with a one-line error
naming the env class, the batch index (run, env) of the first bad entry and its step counter ``t``;
``check_finite=False`` steps it anyway."""
import pytest
import torch

from envs import LQREnv, NLSEnv, PreyPredatorEnv, SegwayEnv, ShipSteeringEnv

ENVS = [LQREnv, NLSEnv, ShipSteeringEnv, SegwayEnv, PreyPredatorEnv]
BAD = [float("nan"), float("inf"), -float("inf")]


def _state_with_bad_action(env, value):
    """Reset state with per-env step counters t = 10 r + e + 3 and a bad last action component in
    envs (0, 2) and (1, 1): the first in row-major order is (run 0, env 2) at t = 5."""
    td = env.reset()
    td.set("t", (10 * torch.arange(2).view(2, 1) + torch.arange(3) + 3).unsqueeze(-1))
    a = env.action_spec.zero()
    a[0, 2, -1] = value
    a[1, 1, 0] = value
    return td.set("action", a)


@pytest.mark.parametrize("value", BAD, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("cls", ENVS, ids=lambda c: c.__name__)
def test_non_finite_action_is_refused(cls, value):
    env = cls([2, 3], seed=0)
    td = _state_with_bad_action(env, value)
    with pytest.raises(ValueError) as info:
        env.step(td)
    msg = str(info.value)
    assert msg.startswith(f"{cls.__name__}: non-finite action") and "\n" not in msg
    assert "batch index (run 0, env 2), step t=5 (2 of 6 envs)" in msg and "check_finite=False" in msg


@pytest.mark.parametrize("cls", ENVS, ids=lambda c: c.__name__)
def test_check_finite_false_steps_it(cls):
    env = cls([2, 3], seed=0, check_finite=False)
    out = env.step(_state_with_bad_action(env, float("nan")))
    assert out["next", "t"][0, 2, 0] == 6
    assert not torch.isfinite(out["next", "observation"][0, 2]).all()   # what the check protects against
    assert torch.isfinite(out["next", "observation"][0, 0]).all()


def test_finite_actions_pass_even_when_their_sum_overflows():
    env = LQREnv([1, 2], dtype=torch.float32, seed=0)
    td = env.reset().set("action", torch.full((1, 2, 2), 3e38))
    env.step(td)   # 4 * 3e38 overflows float32 in the fast-path sum; the exact test lets it through


def test_check_finite_must_be_a_bool():
    with pytest.raises(ValueError, match="check_finite must be True or False, got 'no'"):
        NLSEnv([1], check_finite="no")
