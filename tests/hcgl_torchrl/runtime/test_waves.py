"""Synchronous waves against a trace written out by hand: a countdown env whose episode lengths are
fixed per environment, so every idle step, restart and truncation is known in advance."""
import pytest
import torch
from torchrl.envs import TransformedEnv

from envs._base import BatchedEnv
from hcgl_torchrl.runtime.episodes import EpisodeTracker
from hcgl_torchrl.runtime.waves import IDLE_KEY, SynchronousWaves

LENGTHS = [[1, 3, 2], [2, 2, 2]]          # episode length of each (run, env)


class Countdown(BatchedEnv):
    """State ``[k, L]``: ``k`` steps done of an episode of length ``L``; reward 1 per step."""

    state_dim, action_dim, horizon, gamma = 2, 1, 1000, 1.0
    default_dtype = torch.float64
    lengths = LENGTHS

    def _initial_state(self, shape):
        L = torch.tensor(self.lengths, dtype=self.dtype_).expand(*shape)
        return torch.stack([torch.zeros_like(L), L], -1)

    def _dynamics(self, state, action):
        k = state[..., :1] + 1
        return torch.cat([k, state[..., 1:]], -1), torch.ones_like(k), k >= state[..., 1:]


# root "wave_idle" at steps 0..11 (the step from that state is idle), quantum 4, written out by hand:
# run 0: env 0 ends at 0, env 2 at 1, env 1 at 2; all idle at 3 = the first multiple-of-4 step (clock
# 4), where the idle ones are truncated; the next wave starts at 4, then 8.  Run 1 ends at 1 everywhere.
F, T = False, True
IDLE = [[[F, T, T, T] * 3, [F, F, F, T] * 3, [F, F, T, T] * 3],
        [[F, F, T, T] * 3, [F, F, T, T] * 3, [F, F, T, T] * 3]]
REAL_END = [[[T, F, F, F] * 3, [F, F, T, F] * 3, [F, T, F, F] * 3],
            [[F, T, F, F] * 3, [F, T, F, F] * 3, [F, T, F, F] * 3]]


def _rollout(active=True, quota=None):
    env = Countdown([2, 3], seed=0)
    waves = SynchronousWaves()
    tenv = TransformedEnv(env, waves)
    if active:
        waves.start(4, quota=quota)
    return tenv.rollout(12, break_when_any_done=False)


def test_idle_steps_restarts_and_truncations_by_hand():
    td = _rollout()
    idle = td[IDLE_KEY][..., 0]
    assert idle.tolist() == IDLE
    done = td["next", "done"][..., 0]
    released = torch.tensor([[[F, F, F, T] * 3] * 3] * 2)            # the idle ones truncated at 3, 7, 11
    assert done.tolist() == (torch.tensor(REAL_END) | released).tolist()
    assert td["next", "truncated"][..., 0].tolist() == (released & torch.tensor(IDLE)).tolist()
    assert td["next", "reward"][..., 0].tolist() == (~torch.tensor(IDLE)).double().tolist()
    k = td["observation"][..., 0]
    assert (k[..., [0, 4, 8]] == 0).all()                           # every environment restarts together


def test_a_run_idles_after_its_quota_by_hand():
    # quota 2: both runs run the waves starting at steps 0 and 4 as above, are not released at step 7
    # (clock 8), and idle from step 8 on; the only truncation is the release at step 3
    td = _rollout(quota=2)
    idle = td[IDLE_KEY][..., 0]
    assert idle.tolist() == [[row[:8] + [T] * 4 for row in run] for run in IDLE]
    assert td["next", "truncated"][..., 0].tolist() == [[[F, F, F, T] + [F] * 8] * 3] * 2
    assert td["next", "done"][..., 0].tolist() == [[row[:8] + [F] * 4 for row in run] for run in
                                                   (torch.tensor(REAL_END) | torch.tensor([F, F, F, T] + [F] * 8)).tolist()]
    tr = EpisodeTracker([2, 3], gamma=1.0)
    tr.update(td)
    assert tr.counts().tolist() == [6, 6]                           # 2 waves x 3 environments per run


def test_quota_must_be_positive():
    with pytest.raises(ValueError, match="quota must be a positive int"):
        SynchronousWaves().start(4, quota=0)


def test_tracker_counts_only_real_episodes():
    td = _rollout()
    tr = EpisodeTracker([2, 3], gamma=1.0)
    tr.update(td[..., :6])
    tr.update(td[..., 6:])                                          # straddling batches
    assert tr.counts().tolist() == [9, 9]
    assert sorted(tr.lengths[0]) == [1, 1, 1, 2, 2, 2, 3, 3, 3] and tr.lengths[1] == [2] * 9
    assert sorted(tr.returns[0]) == [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0, 3.0]


def test_inactive_is_the_plain_env():
    td = _rollout(active=False)
    assert not td[IDLE_KEY].any()
    plain = Countdown([2, 3], seed=0).rollout(12, break_when_any_done=False)
    assert torch.equal(td["next", "done"], plain["next", "done"])
    assert torch.equal(td["observation"], plain["observation"])


@pytest.mark.parametrize("mode", ["waves", "async"])
def test_learners_see_no_idle_step_on_ship_hcgl(mode):
    # the ship HCGL agent rolled out in waves (or idling after a quota of 4 episodes per run): every
    # induced transition the extractor emits (C_H's GPOMDP and C_L's PGPE; every learner family reads
    # only these) starts on a real step, and C_H's complete induced episodes are exactly the real episodes
    import sys
    from pathlib import Path

    from hydra import compose, initialize_config_dir

    root = Path(__file__).resolve().parents[3]
    sys.path.insert(0, str(root))
    import train

    with initialize_config_dir(config_dir=str(root / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["+exp=ship_steering_small", "runs=2", "envs_per_run=3"])
    env, agent = train.build(cfg)
    waves = SynchronousWaves()
    tenv = agent.wrap_env(env)
    tenv.insert_transform(0, waves)
    waves.start(50) if mode == "waves" else waves.start_async(4)
    td = tenv.rollout(400, policy=agent, break_when_any_done=False)
    idle = td[IDLE_KEY][..., 0]
    assert idle.any() and not idle.all()
    data = agent.induced(td)
    for name, d in data.items():
        r, e, t = d.transitions["batch_index"][:, 0], d.transitions["batch_index"][:, 1], d.transitions["t"]
        assert len(t) > 0 and not idle[r, e, t].any(), name
    real_ends = int((td["next", "done"][..., 0] & ~idle).sum())
    assert real_ends > 0 and data["C_H"].n_episodes == real_ends


class _SlowRun(Countdown):
    """Run 0's episodes last 1 step, run 1's 6."""

    lengths = [[1, 1, 1], [6, 6, 6]]


class _EpisodeCounter:
    def __init__(self):
        self.seen = torch.zeros(2, dtype=torch.int64)

    def observe(self, data):
        self.seen += torch.bincount(data.episodes["run"].reshape(-1), minlength=2)
        return None


def test_trainer_gives_each_run_exactly_its_quota_of_episodes():
    # 4 training episodes per run, 3 environments: 2 waves per run.  Run 1's waves take 6 steps (12 in
    # all); run 0's take 2 (batches of 2 steps), so without the quota it would run 6 waves (18 episodes)
    # meanwhile.  With it, the learner sees 2 x 3 = 6 episodes of each run, the original's count.
    from hcgl_torchrl.blocks import ControlBlock
    from hcgl_torchrl.graph import ACTION, REWARD, STATE, ControlGraph
    from hcgl_torchrl.runtime.trainer import Trainer

    env = _SlowRun([2, 3], seed=0)
    counter = _EpisodeCounter()
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: torch.zeros(*x.shape[:-1], 1, dtype=x.dtype), learner=counter,
                            in_dim=2, out_dim=1))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    tr = Trainer(env, g.compile(env=env), train_episodes=4, eval_episodes=1, steps_per_batch=2, synchronous=True)
    tr.train_epoch(1)
    assert counter.seen.tolist() == [6, 6]


# ---------------------------------------------------------------- idle after quota (start_async)
class _Async(Countdown):
    """Run 0: episodes of 1 and 3 steps; run 1: both 2 steps (they end together)."""

    lengths = [[1, 3], [2, 2]]


def _async_rollout(quota, steps=6):
    waves = SynchronousWaves()
    tenv = TransformedEnv(_Async([2, 2], seed=0), waves)
    waves.start_async(quota)
    return tenv.rollout(steps, break_when_any_done=False)


def test_async_quota_idles_each_env_when_its_run_has_started_its_quota_by_hand():
    # quota 3, written out by hand.  Run 0: env 0 ends at 0 (3rd start: it restarts), ends again at 1
    # (quota started: idle from 2); env 1 ends at 2, idle from 3.  Run 1: both end at 1 with one start
    # left: env 0 (lower index) restarts and ends at 3, env 1 idles from 2.
    td = _async_rollout(3)
    idle = td[IDLE_KEY][..., 0]
    assert idle.tolist() == [[[F, F, T, T, T, T], [F, F, F, T, T, T]],
                             [[F, F, F, F, T, T], [F, F, T, T, T, T]]]
    assert td["next", "done"][..., 0].tolist() == [[[T, T, F, F, F, F], [F, F, T, F, F, F]],
                                                   [[F, T, F, T, F, F], [F, T, F, F, F, F]]]
    assert not td["next", "truncated"].any()                        # idling never ends in the phase
    assert td["next", "reward"][..., 0].tolist() == (~idle).double().tolist()
    k = td["observation"][..., 0]                                   # the state is frozen while idle
    assert k.tolist() == [[[0, 0, 0, 0, 0, 0], [0, 1, 2, 0, 0, 0]], [[0, 1, 0, 1, 0, 0], [0, 1, 0, 0, 0, 0]]]
    tr = EpisodeTracker([2, 2], gamma=1.0)
    tr.update(td)
    assert tr.counts().tolist() == [3, 3]
    assert sorted(tr.lengths[0]) == [1, 1, 3] and tr.lengths[1] == [2, 2, 2]


def test_async_quota_below_the_envs_per_run_idles_the_rest_from_the_first_step():
    td = _async_rollout(1, steps=4)
    idle = td[IDLE_KEY][..., 0]
    # run 0: env 0's one episode ends at 0; run 1: env 0's at 1; env 1 of each run never starts one
    assert idle.tolist() == [[[F, T, T, T], [T, T, T, T]], [[F, F, T, T], [T, T, T, T]]]
    tr = EpisodeTracker([2, 2], gamma=1.0)
    tr.update(td)
    assert tr.counts().tolist() == [1, 1]


def test_async_quota_must_be_positive_and_stop_makes_the_plain_env():
    with pytest.raises(ValueError, match="start_async: quota must be a positive int"):
        SynchronousWaves().start_async(0)
    waves = SynchronousWaves()
    tenv = TransformedEnv(_Async([2, 2], seed=0), waves)
    waves.start_async(1)
    waves.stop()
    td = tenv.rollout(6, break_when_any_done=False)
    assert not td[IDLE_KEY].any()
    assert torch.equal(td["next", "done"], _Async([2, 2], seed=0).rollout(6, break_when_any_done=False)["next", "done"])
