"""LossLearner: per-run independence, exact resume, SMDP targets, a learning check with a known optimum."""
import io

import cloudpickle
import pytest
import torch
from tensordict import TensorDict

from hcgl_torchrl.induced import InducedData
from hcgl_torchrl.learners.torchrl_loss import dqn_loss_learner, ppo_learner, sac_learner, td3_learner
from hcgl_torchrl.learners.torchrl_loss.stacking import loss_networks

R = 2


def _transitions(state, action, reward, next_state, run, t=None, terminated=None, n_steps=None, log_prob=None):
    M = state.shape[0]
    z = torch.zeros(M, dtype=torch.bool)
    td = TensorDict({
        "batch_index": torch.stack([run, torch.zeros(M, dtype=torch.long)], -1), "run": run,
        "t": torch.arange(M) if t is None else t, "state": state, "action": action, "reward": reward.reshape(M, 1),
        "next_state": next_state, "local_terminal": z, "terminated": z if terminated is None else terminated,
        "truncated": z.clone(), "last": z if terminated is None else terminated,
        "n_steps": torch.ones(M, dtype=torch.long) if n_steps is None else n_steps,
        "episode": torch.zeros(M, dtype=torch.long), "step": torch.zeros(M, dtype=torch.long)}, [M])
    if log_prob is not None:
        td.set("records", TensorDict({"log_prob": log_prob.reshape(M, 1)}, [M]))
    return InducedData("C", td, TensorDict({"run": torch.zeros(0, dtype=torch.long)}, [0]))


def _data(seed, M=24, k=1, discrete=None, changed_run0=False, on_policy=False):
    """Transitions of R runs interleaved (run = index % R), time ordered per run; with
    ``changed_run0`` run 0's states and rewards differ, run 1's rows are the same."""
    g = torch.Generator().manual_seed(seed)
    run = torch.arange(M) % R
    s = torch.randn(M, 3, generator=g)
    s2 = torch.randn(M, 3, generator=g)
    r = torch.randn(M, generator=g)
    a = (torch.randint(0, discrete, (M, 1), generator=g).float() if discrete else
         torch.rand(M, k, generator=g) * 2 - 1)
    lp = torch.randn(M, generator=g) if on_policy else None
    if changed_run0:
        g0 = torch.Generator().manual_seed(seed + 999)
        m = run == 0
        s[m] = torch.randn(int(m.sum()), 3, generator=g0)
        r[m] = torch.randn(int(m.sum()), generator=g0) * 5
    return _transitions(s, a, r, s2, run, t=torch.arange(M) // R, log_prob=lp)


LEARNERS = {
    "sac": lambda: sac_learner(3, [-1.0], [1.0], R, hidden=(8, 8), batch_size=8, initial_size=4, seed=3),
    "td3": lambda: td3_learner(3, [-1.0], [1.0], R, hidden=(8, 8), batch_size=8, initial_size=4, seed=3),
    "dqn": lambda: dqn_loss_learner(3, 3, R, hidden=(8, 8), batch_size=8, initial_size=4, seed=3,
                                    target_update=("hard", 3)),
    "ppo": lambda: ppo_learner(3, [-1.0], [1.0], R, hidden=(8, 8), batch_size=6, frames_per_update=12, seed=3),
}


def _data_for(name, seed, changed_run0=False):
    return _data(seed, discrete=3 if name == "dqn" else None, changed_run0=changed_run0, on_policy=name == "ppo")


def _per_run(L, r):
    """Every parameter, target parameter and Adam moment of run ``r`` (run dim after the ensemble dims)."""
    out = {}
    for name in loss_networks(L.loss_module):
        for prefix in ("", "target_"):
            P = getattr(L.loss_module, f"{prefix}{name}_params", None)
            if P is None or (prefix and f"target_{name}_params" not in L.loss_module._modules):
                continue
            e = len(P.batch_size)
            for key, v in P.items(True, True):
                out[(prefix + name, key)] = v.data.select(e, r).clone()
                st = L.optimizer.state.get(v, {})
                for m in ("exp_avg", "exp_avg_sq"):
                    if m in st:
                        out[(prefix + name, key, m)] = st[m].select(e, r).clone()
    return out


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_runs_are_independent(name):
    """Only run 0's data changes: run 1's parameters, targets and optimiser moments stay bit-identical."""
    A, B = LEARNERS[name](), LEARNERS[name]()
    for i in range(3):
        A.observe(_data_for(name, i))
        B.observe(_data_for(name, i, changed_run0=True))
    assert A.n_updates == B.n_updates > 0
    a1, b1 = _per_run(A, 1), _per_run(B, 1)
    assert any(k[-1] == "exp_avg" for k in a1)
    for k in a1:
        assert torch.equal(a1[k], b1[k]), k
    a0, b0 = _per_run(A, 0), _per_run(B, 0)
    assert any(not torch.equal(a0[k], b0[k]) for k in a0 if k[0].startswith(("actor", "value", "qvalue")))


def _roundtrip(obj):
    buf = io.BytesIO()
    torch.save(obj, buf, pickle_module=cloudpickle)
    buf.seek(0)
    return torch.load(buf, weights_only=False)


@pytest.mark.parametrize("name", ["sac", "td3", "ppo"])
def test_resume_is_exact_and_global_rng_untouched(name):
    L = LEARNERS[name]()
    x = torch.linspace(-1, 1, R * 4 * 3).reshape(R, 4, 3)
    L.observe(_data_for(name, 0))
    L.policy(x)
    copy = _roundtrip(L)
    g = torch.get_rng_state()
    for i in (1, 2):
        for learner in (L, copy):
            learner.observe(_data_for(name, i))
    a, b = L.policy(x), copy.policy(x)
    assert torch.equal(torch.get_rng_state(), g)          # neither acting nor updating drew from it
    assert torch.equal(a, b)
    pa, pb = dict(L.loss_module.named_parameters()), dict(copy.loss_module.named_parameters())
    assert pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)
    assert L.n_updates == copy.n_updates > 0


def test_dqn_target_is_smdp():
    """TD(0) through the key mapping: y = r + gamma^N (1 - terminated) max_u Q_target(x', u), by hand."""
    L = dqn_loss_learner(3, 2, 1, hidden=(4,), batch_size=4, initial_size=4, gamma=0.9)
    g = torch.Generator().manual_seed(0)
    s, s2 = torch.randn(4, 3, generator=g), torch.randn(4, 3, generator=g)
    N = torch.tensor([1, 2, 5, 3])
    term = torch.tensor([False, False, False, True])
    data = _transitions(s, torch.tensor([[0.0], [1.0], [1.0], [0.0]]), torch.tensor([1.0, -2.0, 0.5, 3.0]), s2,
                        torch.zeros(4, dtype=torch.long), terminated=term, n_steps=N)
    from hcgl_torchrl.learners.torchrl_loss.keys import loss_rows
    rows = loss_rows(data.transitions, L.keys, n_actions=2, dtype=torch.float32).unsqueeze(0)   # [R=1, 4]
    W = [(lin.weight.data[0], lin.bias.data[0]) for lin in L.policy.actor.modules() if hasattr(lin, "n_runs")]
    q = lambda x: torch.relu(x @ W[0][0].T + W[0][1]) @ W[1][0].T + W[1][1]  # noqa: E731  (target = online here)
    y = torch.tensor([1.0, -2.0, 0.5, 3.0]) + (0.9 ** N.float()) * (~term) * q(s2).max(-1).values
    pred = q(s).gather(1, torch.tensor([[0], [1], [1], [0]]))[:, 0]
    expected = torch.nn.functional.mse_loss(pred, y)          # DQNLoss default distance: l2
    assert torch.allclose(L.loss_module(rows)["loss"], expected, atol=1e-6)


def test_td3_learns_a_bandit_optimum():
    """One-step bandit, reward -(a - 0.5)^2 on a in [-1, 1]: both runs' deterministic actions reach 0.5."""
    L = td3_learner(1, [-1.0], [1.0], R, hidden=(64,), batch_size=128, initial_size=64, lr=5e-3, sigma=0.5, seed=0)
    x = torch.ones(R, 16, 1)
    run = torch.arange(R).repeat_interleave(16)
    M = R * 16
    for _ in range(26):
        a = L.policy(x)                                  # training: noisy actions
        r = -(a - 0.5) ** 2
        L.observe(_transitions(x.reshape(M, 1), a.reshape(M, 1), r.reshape(M), x.reshape(M, 1), run,
                               terminated=torch.ones(M, dtype=torch.bool)))
    L.policy.train(False)
    greedy = L.policy(x[:, :1])[:, 0, 0]                 # [R]
    assert (greedy - 0.5).abs().max() < 0.08, greedy
