"""The trainer's idle-after-quota training phases against traces written out by hand: a countdown env
whose episode lengths are fixed per environment (run 0: 1 and 3 steps, run 1: 2 and 2), R = 2, E = 2,
so every episode, idle step and learner update is known in advance (the env trace itself:
``test_waves.py``, ``test_async_quota_*``)."""
import pytest
import torch

from hcgl_torchrl.blocks import ControlBlock
from hcgl_torchrl.graph import ACTION, REWARD, STATE, ControlGraph
from hcgl_torchrl.runtime.trainer import Trainer

from .test_waves import _Async


class _EpisodeCounter:
    """A learner that records, per call, how many complete induced episodes of each run it received,
    and the runs of the induced transitions (each one a step of a real episode)."""

    def __init__(self):
        self.calls: list[list[int]] = []

    def observe(self, data):
        self.calls.append(torch.bincount(data.episodes["run"].reshape(-1), minlength=2).tolist())
        return None


def _trainer(learner, idle: bool, T: int, block=None):
    env = _Async([2, 2], seed=0)
    g = ControlGraph()
    g.add("C", block if block is not None else
          ControlBlock(lambda x: torch.zeros(*x.shape[:-1], 1, dtype=x.dtype), learner=learner, in_dim=2, out_dim=1))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    return Trainer(env, g.compile(env=env, runs=2), train_episodes=3, eval_episodes=3, steps_per_batch=T,
                   idle_after_quota=idle)


def test_each_run_learns_from_exactly_its_first_three_started_episodes():
    # batches of one step.  Idle after quota: run 0's episodes end at steps 0, 1 (env 0) and 2 (env 1),
    # then run 0 idles entirely at step 3 (no episode, no update); run 1's end at 1 (both envs) and 3
    # (env 0, the one restart left); the phase ends after step 3 with [3, 3].
    counter = _EpisodeCounter()
    res = _trainer(counter, idle=True, T=1).train_epoch(1)
    assert counter.calls == [[1, 0], [1, 2], [1, 0], [0, 1]]
    # idle (root) steps of the 4 x [2, 2] training steps: run 0 env 0 at 2, 3, env 1 at 3; run 1 env 1 at 2, 3
    assert res.idle_steps == 5
    assert res.env_steps == 4 * 4 + 4 * 4        # + the evaluation's 4 steps (below), never idle


def test_without_idling_a_fast_run_keeps_learning_until_the_slowest_is_done():
    # the same phase without the quota: run 0 restarts env 0 at every step (episodes at 0, 1, 2, 3) and
    # ends env 1 at 2; run 1 ends both envs at 1 and 3: the learner sees 5 and 4 episodes
    counter = _EpisodeCounter()
    res = _trainer(counter, idle=False, T=1).train_epoch(1)
    assert counter.calls == [[1, 0], [1, 2], [2, 0], [1, 2]]
    assert res.idle_steps == 0


@pytest.mark.parametrize("idle", [True, False])
def test_gpomdp_updates_each_run_once_per_episode_of_its_quota(idle):
    # GPOMDP fitting every episode (a zero step: only the update count matters): 3 updates per run
    # with the quota, 5 and 4 without (the counts above), in batches of 2 steps
    from hcgl_torchrl.learners import GPOMDP, FixedStep
    from hcgl_torchrl.policies import GaussianPolicy

    pol = GaussianPolicy(2, 1, std=1.0, n_runs=2, seed=0)
    learner = GPOMDP(pol, n_episodes=1, step=FixedStep(0.0))
    res = _trainer(None, idle=idle, T=2, block=ControlBlock(pol, learner=learner)).train_epoch(1)
    assert learner.n_updates.tolist() == ([3, 3] if idle else [5, 4])
    # either way both runs update in both batches (with the quota: 2, then 1 episode each)
    assert res.learner_stats["C"]["n_updates"].tolist() == [2, 2]


@pytest.mark.parametrize("idle", [True, False])
def test_evaluation_never_idles_and_J_is_the_first_started_episodes(idle):
    # gamma 1, reward 1 per step: J is the mean length of each run's first 3 started episodes, in start
    # order (ties: env index): run 0 (step 0, env 0) 1, (0, env 1) 3, (1, env 0) 1 -> 5/3; run 1 (0, env 0)
    # 2, (0, env 1) 2, (2, env 0) 2 -> 2.  The last of them ends at step 3 (run 1's third), so the phase
    # takes 4 steps, and it idles nowhere.
    tr = _trainer(_EpisodeCounter(), idle=idle, T=1)
    for res in (tr.evaluate(0), tr.train_epoch(1)):
        torch.testing.assert_close(res.J, torch.tensor([5 / 3, 2.0], dtype=torch.float64))
        torch.testing.assert_close(res.L, torch.tensor([5 / 3, 2.0], dtype=torch.float64))
    res = tr.evaluate(2)
    assert res.idle_steps == 0 and res.env_steps == 4 * 4


def test_idle_after_quota_must_be_a_bool():
    with pytest.raises(ValueError, match="idle_after_quota must be true or false"):
        Trainer(_Async([2, 2], seed=0), None, train_episodes=1, eval_episodes=1, idle_after_quota="yes")
