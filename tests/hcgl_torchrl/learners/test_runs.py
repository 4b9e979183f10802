"""Per-run buffering and masked updates: runs are independent, become ready at different times,
episodes may straddle batches; non-finite returns raise an error naming the learner and the block;
SMDP discounting; step rules."""
import pytest
import torch
from tensordict import TensorDict

from envs import LQREnv
from hcgl_torchrl.induced import InducedData
from hcgl_torchrl.learners import (ENAC, GPOMDP, PGPE, REINFORCE, REPS, RWR, AdaptiveStep, EpisodeRunner,
                                   FixedStep, NonFiniteReturnError)
from hcgl_torchrl.policies import (BlackBoxPolicy, CholeskyGaussianDistribution, DiagonalGaussianDistribution,
                                   GaussianPolicy, LinearPolicy)

R, E, H = 2, 6, 5


def _make(name):
    """(learner, params(), runner) for a 2-run learner on a short LQR."""
    env = LQREnv([R, E], dtype=torch.float64, seed=0, horizon=H)
    if name in ("REINFORCE", "GPOMDP", "ENAC"):
        pol = GaussianPolicy(2, 2, std=0.5, weights=-0.3 * torch.eye(2), n_runs=R, seed=1)
        learner = {"REINFORCE": REINFORCE, "GPOMDP": GPOMDP, "ENAC": ENAC}[name](
            pol, n_episodes=E, step=AdaptiveStep(1e-2), gamma=0.9)
        return learner, pol.get_params, EpisodeRunner(env, pol, block="C_L")
    dist = (CholeskyGaussianDistribution if name == "RWR" else DiagonalGaussianDistribution)(
        -0.3 * torch.eye(2).reshape(-1), 0.1 * torch.eye(4) if name == "RWR" else 0.1, n_runs=R, seed=1)
    learner = {"PGPE": lambda: PGPE(dist, E, step=AdaptiveStep(1e-2), gamma=0.9),
               "RWR": lambda: RWR(dist, E, beta=0.01, gamma=0.9),
               "REPS": lambda: REPS(dist, E, eps=0.5, gamma=0.9)}[name]()
    return learner, dist.get_params, EpisodeRunner(env, BlackBoxPolicy(LinearPolicy(2, 2, n_runs=R), dist), block="C_L")


ALL = ["REINFORCE", "GPOMDP", "ENAC", "PGPE", "RWR", "REPS"]


def _select(data, keep_tr, keep_ep):
    return InducedData(data.block, data.transitions[keep_tr], data.episodes[keep_ep])


@pytest.mark.parametrize("name", ALL)
def test_changing_run_0_changes_nothing_in_run_1(name):
    la, pa, runner = _make(name)
    lb, pb, _ = _make(name)
    data = runner.run()
    other = data.transitions.clone()
    run0 = other["run"] == 0
    scale = 1.0 + 0.3 * other["batch_index"][run0, 1:].double()   # not affine in J (PGPE, REPS are invariant to that)
    other["reward"][run0] = other["reward"][run0] * scale
    other["state"][run0] = other["state"][run0] + 0.5
    eps = data.episodes.clone()
    eps["return"][eps["run"] == 0] *= 1.0 + 0.3 * eps["batch_index"][eps["run"] == 0, 1].double()
    before = pa().clone()
    sa, sb = la.observe(data), lb.observe(InducedData(data.block, other, eps))
    assert sa["updated"].all() and sb["updated"].all()
    assert torch.equal(pa()[1], pb()[1]) and not torch.equal(pa()[1], before[1])
    assert not torch.allclose(pa()[0], pb()[0])


@pytest.mark.parametrize("name", ["GPOMDP", "REPS"])
def test_runs_become_ready_at_different_times(name):
    la, pa, runner = _make(name)
    lb, pb, _ = _make(name)
    d1, d2 = runner.run(), runner.run()
    # run 1 has only 4 of its 6 episodes in the first batch; the other 2 come with the second
    late = lambda td: (td["run"] == 1) & (td["batch_index"][:, 1] >= 4)  # noqa: E731
    first = _select(d1, ~late(d1.transitions), ~late(d1.episodes))
    second_tr = torch.cat([d1.transitions[late(d1.transitions)], d2.transitions[d2.transitions["run"] == 0]])
    second_ep = torch.cat([d1.episodes[late(d1.episodes)], d2.episodes[d2.episodes["run"] == 0]])
    before = pa().clone()
    s1 = la.observe(first)
    assert s1["updated"].tolist() == [True, False] and torch.isnan(s1["J"][1])
    assert torch.equal(pa()[1], before[1]) and not torch.equal(pa()[0], before[0])
    assert la.buffer.counts().tolist() == [0, 4]
    s2 = la.observe(InducedData(d1.block, second_tr, second_ep))
    assert s2["updated"].tolist() == [True, True]
    # run 1's update saw exactly its 6 episodes of wave 1: the same as a learner fed wave 1 at once
    lb.observe(d1)
    torch.testing.assert_close(pa()[1], pb()[1])


def test_episodes_straddling_batches_and_missing_starts():
    la, pa, runner = _make("GPOMDP")
    lb, pb, _ = _make("GPOMDP")
    d = runner.run()
    early = d.transitions["step"] < 2
    none = torch.zeros(len(d.episodes), dtype=torch.bool)
    assert la.observe(_select(d, early, none)) is None              # transitions only: no episode complete yet
    la.observe(_select(d, ~early, ~none))
    lb.observe(d)
    torch.testing.assert_close(pa(), pb())
    assert la.buffer.n_transitions == 0
    # an episode whose first transitions were never observed is dropped, not used
    lc, pc, _ = _make("GPOMDP")
    miss = (d.transitions["run"] == 0) & (d.transitions["batch_index"][:, 1] == 0) & early
    st = lc.observe(_select(d, ~miss, ~none))
    assert st["updated"].tolist() == [False, True] and lc.buffer.counts().tolist() == [5, 0]
    st = lc.observe(runner.run())
    assert st["updated"].tolist() == [True, True] and lc.buffer.counts().tolist() == [5, 0]


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_returns_raise_naming_learner_and_block(name, bad):
    learner, params, runner = _make(name)
    d = runner.run()
    tr = d.transitions.clone()
    tr["reward"][(tr["run"] == 1) & (tr["step"] == 3)] = bad
    before = params().clone()
    with pytest.raises(NonFiniteReturnError, match=rf"{name} learner of block 'C_L'.*run\(s\) \[1\]"):
        learner.observe(InducedData(d.block, tr, d.episodes))
    assert torch.equal(params(), before) and learner.buffer.n_transitions == 0
    assert learner.observe(d)["updated"].all()                      # the learner still works afterwards


def test_smdp_time_discount_and_accumulated_rewards():
    """gamma^(env steps) with n_steps = (3, 2, 1): discounts 1, g^3, g^5; reward r_k as given."""
    pol = GaussianPolicy(1, 1, std=1.0)
    learner = GPOMDP(pol, n_episodes=1, step=0.0, gamma=0.5, discount="time")
    M = 3
    z = torch.zeros(M, dtype=torch.bool)
    tr = TensorDict({"batch_index": torch.zeros(M, 2, dtype=torch.long), "run": torch.zeros(M, dtype=torch.long),
                     "state": torch.zeros(M, 1), "action": torch.zeros(M, 1),
                     "reward": torch.tensor([[1.0], [2.0], [4.0]]), "n_steps": torch.tensor([3, 2, 1]),
                     "episode": torch.zeros(M, dtype=torch.long), "step": torch.arange(M), "last": z},
                    batch_size=[M])
    ep = TensorDict({"batch_index": torch.zeros(1, 2, dtype=torch.long), "run": torch.zeros(1, dtype=torch.long),
                     "episode": torch.zeros(1, dtype=torch.long), "return": torch.tensor([7.0]),
                     "length": torch.tensor([3])}, batch_size=[1])
    batch = learner.ingest(InducedData("C_H", tr, ep))
    assert batch.discount[0, 0].tolist() == [1.0, 0.125, 0.03125]
    assert batch.returns.item() == 1.0 + 0.125 * 2 + 0.03125 * 4
    learner.buffer.discount = "decision"
    learner.buffer.add(InducedData("C_H", tr, ep), learner.transition_fields(tr))
    assert learner.buffer.pop().returns.item() == 1.0 + 0.5 * 2 + 0.25 * 4


def test_step_rules():
    g = torch.tensor([[3.0, 4.0], [0.0, 0.0]], dtype=torch.float64)
    d, size = AdaptiveStep(0.25)(g)
    # Delta = sqrt(eps / g'g) g: ||Delta||^2 = eps; a zero gradient gives no step
    torch.testing.assert_close(d, torch.tensor([[0.3, 0.4], [0.0, 0.0]], dtype=torch.float64))
    torch.testing.assert_close(size, torch.tensor([0.1, 0.0], dtype=torch.float64))
    d, size = AdaptiveStep(0.25, max_size=1e3)(torch.tensor([[3e-6, 4e-6]], dtype=torch.float64))
    torch.testing.assert_close(d, torch.tensor([[3e-3, 4e-3]], dtype=torch.float64))   # capped: 1e3 * g
    d, size = FixedStep(0.5)(g)
    assert d.tolist() == [[1.5, 2.0], [0.0, 0.0]] and size.tolist() == [0.5, 0.5]


def test_one_update_per_n_episodes_so_nothing_piles_up():
    env = LQREnv([R, E], dtype=torch.float64, seed=0, horizon=H)
    pol = GaussianPolicy(2, 2, std=0.5, n_runs=R, seed=1)
    learner = GPOMDP(pol, n_episodes=E // 2, step=AdaptiveStep(1e-2), gamma=0.9)
    stats = learner.observe(EpisodeRunner(env, pol).run())
    assert stats["updates"].tolist() == [2, 2] and learner.buffer.counts().tolist() == [0, 0]
    assert learner.buffer.n_transitions == 0 and learner.n_updates.tolist() == [2, 2]
