"""R runs in one learner are independent: run r's parameters depend only on run r's data."""
import pytest
import torch

from hcgl_torchrl.value import DQNLearner, QLambdaLearner
from value_helpers import ChainSMDP, chain_episodes, induced, transitions


def _data(R, M, seed, change_run0=False):
    g = torch.Generator().manual_seed(seed)
    s, s2 = torch.rand(R * M, 4, generator=g), torch.rand(R * M, 4, generator=g)
    a = torch.randint(0, 3, (R * M,), generator=g)
    r = torch.randn(R * M, generator=g)
    run = torch.arange(R).repeat_interleave(M)
    if change_run0:
        r = torch.where(run == 0, r * 10 + 3, r)
        s = torch.where((run == 0).unsqueeze(-1), s.flip(0), s)
    return induced(transitions(s, a, r, s2, n_steps=torch.randint(1, 5, (R * M,), generator=g), run=run))


@pytest.mark.parametrize("double", [False, True])
def test_dqn_runs_are_independent(double):
    R = 3
    kw = dict(hidden=(16,), batch_size=8, initial_size=8, max_size=64, target_update=5, double=double, seed=7,
              decisions_per_update=1.0)
    A, B = DQNLearner(4, 3, n_runs=R, **kw), DQNLearner(4, 3, n_runs=R, **kw)
    for k in range(3):
        A.observe(_data(R, 12, seed=k))
        B.observe(_data(R, 12, seed=k, change_run0=True))
    assert A.n_updates == B.n_updates == 36
    for pa, pb in zip(A.loss_module.parameters(), B.loss_module.parameters()):
        assert not torch.equal(pa[0], pb[0])                  # run 0 saw other data ...
        assert torch.equal(pa[1:], pb[1:])                    # ... runs 1, 2 are bit-for-bit unchanged
    ta = A.loss_module.target_value_network_params.flatten_keys(".")
    tb = B.loss_module.target_value_network_params.flatten_keys(".")
    assert all(torch.equal(ta[k][1:], tb[k][1:]) for k in ta.keys())


def test_batched_gradient_equals_each_single_run_gradient():
    R = 3
    many = DQNLearner(4, 3, n_runs=R, hidden=(16,), batch_size=8, initial_size=8, max_size=64, seed=5)
    many.observe(_data(R, 12, seed=0))
    batch = many.buffer.sample_runs()
    many.optimizer.zero_grad()
    (many.loss_module(batch)["loss"] * R).backward()
    for r in range(R):
        one = DQNLearner(4, 3, n_runs=1, hidden=(16,), batch_size=8, initial_size=8, max_size=64)
        with torch.no_grad():
            for p1, pm in zip(one.loss_module.parameters(), many.loss_module.parameters()):
                p1.copy_(pm[r:r + 1])
            tp1 = one.loss_module.target_value_network_params.flatten_keys(".")
            tpm = many.loss_module.target_value_network_params.flatten_keys(".")
            for k in tp1.keys():
                tp1[k].data.copy_(tpm[k][r:r + 1])
        one.loss_module(batch[r:r + 1])["loss"].backward()
        for p1, pm in zip(one.loss_module.parameters(), many.loss_module.parameters()):
            torch.testing.assert_close(p1.grad[0], pm.grad[r], atol=1e-6, rtol=1e-5)


def test_q_lambda_runs_are_independent():
    env, R, E = ChainSMDP(), 3, 2
    base = chain_episodes(env, R, E, T=40, seed=0)
    other = chain_episodes(env, R, E, T=40, seed=1)
    mixed = base.clone()
    run0 = base["run"] == 0
    mixed[run0] = other[other["run"] == 0]
    A, B = (QLambdaLearner(5, 2, n_runs=R, n_envs=E, gamma=0.9, lr=0.2) for _ in range(2))
    A.observe(induced(base))
    B.observe(induced(mixed))
    assert not torch.equal(A.qnet.weight[0], B.qnet.weight[0])
    assert torch.equal(A.qnet.weight[1:], B.qnet.weight[1:])


def test_nan_update_raises_and_leaves_parameters_alone():
    L = DQNLearner(4, 3, hidden=(8,), batch_size=4, initial_size=100, max_size=100)
    data = _data(1, 8, seed=0)
    data.transitions["reward"][:] = float("nan")
    L.observe(data)                                        # warm-up: stored, no update yet
    before = [p.detach().clone() for p in L.loss_module.parameters()]
    with pytest.raises(FloatingPointError, match="non-finite loss"):
        L.update(1)
    assert all(torch.equal(p, q) for p, q in zip(before, L.loss_module.parameters()))


def test_state_dict_round_trip_continues_identically(tmp_path):
    kw = dict(hidden=(8,), batch_size=4, initial_size=4, max_size=32, target_update=3, seed=2)
    A = DQNLearner(4, 3, n_runs=2, **kw)
    A.observe(_data(2, 10, seed=0))
    A.save_buffer(tmp_path / "rb")
    torch.save(A.state_dict(), tmp_path / "learner.pt")
    B = DQNLearner(4, 3, n_runs=2, **{**kw, "seed": 99})
    B.load_state_dict(torch.load(tmp_path / "learner.pt", weights_only=False))
    B.load_buffer(tmp_path / "rb")
    for L in (A, B):
        L.observe(_data(2, 10, seed=1))
    for pa, pb in zip(A.loss_module.parameters(), B.loss_module.parameters()):
        assert torch.equal(pa, pb)
