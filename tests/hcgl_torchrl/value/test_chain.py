"""On a small chain SMDP with Q* from value iteration, DQN and Q(lambda) reach Q*."""
import pytest
import torch

from hcgl_torchrl.value import DQNLearner, QLambdaLearner
from value_helpers import ChainSMDP, chain_episodes, induced, transitions

GAMMA = 0.9
EYE = torch.eye(5)


def test_reference_is_sensitive_to_gamma_n():
    env = ChainSMDP()
    smdp, mdp = env.q_star(GAMMA), env.q_star(GAMMA, smdp=False)
    assert (smdp - mdp).abs().max() > 0.5                    # gamma^N matters on this chain
    assert smdp.argmax(-1).tolist() == [0, 0, 1, 0]           # and it changes the greedy policy vs. MDP
    assert mdp.argmax(-1).tolist() != smdp.argmax(-1).tolist()


def _all_pairs(env, R):
    """Every (state, action) of states 0..3 four times per run; every fifth non-terminal row truncated."""
    s = torch.arange(4).repeat_interleave(2).repeat(4)
    a = torch.arange(2).repeat(16)
    s2, r, n, term = env.step(s, a)
    trunc = torch.zeros_like(term)
    trunc[::5] = ~term[::5]
    rep = lambda x: x.repeat(R, *([1] * (x.ndim - 1))) if x.ndim > 1 else x.repeat(R)  # noqa: E731
    return transitions(rep(EYE[s]), rep(a), rep(r), rep(EYE[s2]), n_steps=rep(n), terminated=rep(term),
                       truncated=rep(trunc), run=torch.arange(R).repeat_interleave(s.numel()))


@pytest.mark.parametrize("double", [False, True])
def test_dqn_reaches_q_star(double):
    env, R = ChainSMDP(), 2
    tr = _all_pairs(env, R)
    L = DQNLearner(5, 2, n_runs=R, hidden=(32,), lr=1e-2, optimizer="adam", loss_function="l2", gamma=GAMMA,
                   batch_size=32, initial_size=16, max_size=1000, target_update=30, double=double, seed=1,
                   decisions_per_update=len(tr) / R / 500)
    stats = L.observe(induced(tr))
    assert stats["updates"] == 500 and stats["buffer_min"] == 32
    q = L.qnet(EYE[:4].expand(R, 4, 5))
    torch.testing.assert_close(q, env.q_star(GAMMA).float().expand(R, 4, 2), atol=0.05, rtol=0)


def test_q_lambda_reaches_q_star():
    env, R, E = ChainSMDP(), 2, 3
    tr = chain_episodes(env, R, E, T=400)
    assert tr["truncated"].any() and tr["terminated"].any()
    L = QLambdaLearner(5, 2, n_runs=R, n_envs=E, gamma=GAMMA, lam=0.9, lr=0.2)
    half = len(tr) // 2          # episodes straddle the two batches: traces carry over
    L.observe(induced(tr[:half]))
    L.observe(induced(tr[half:]))
    q = L.qnet(EYE[:4].expand(R, 4, 5))
    torch.testing.assert_close(q, env.q_star(GAMMA).float().expand(R, 4, 2), atol=1e-3, rtol=0)


def _two_step_episode():
    eye = torch.eye(3)
    # s0 --a1, r=1, N=2--> s1 --a0, r=2, N=3--> s2 (absorbing)
    return transitions(eye[[0, 1]], [1, 0], [1.0, 2.0], eye[[1, 2]], n_steps=[2, 3], terminated=[0, 1], t=[0, 5])


@pytest.mark.parametrize("split", [False, True])
def test_q_lambda_traces_by_hand(split):
    lam, g, lr = 0.5, 0.9, 0.1
    L = QLambdaLearner(3, 2, gamma=g, lam=lam, lr=lr)
    tr = _two_step_episode()
    for part in ([tr[:1], tr[1:]] if split else [tr]):
        L.observe(induced(part))
    # step 1: delta = 1 + g^2 * 0 = 1;  step 2 (a0 greedy on ties): e[s0,a1] = lam g^2, delta = 2
    expected = torch.tensor([[0.0, lr * 1 + lr * 2 * lam * g ** 2], [lr * 2, 0.0], [0.0, 0.0]])
    torch.testing.assert_close(L.qnet.weight[0], expected)


def test_q_lambda_cuts_traces_after_exploratory_action():
    g, lr = 0.9, 0.1
    L = QLambdaLearner(3, 2, gamma=g, lam=0.5, lr=lr)
    with torch.no_grad():
        L.qnet.weight[0, 1, 1] = 5.0          # in s1 the greedy action is a1; the episode takes a0
    L.observe(induced(_two_step_episode()))
    # step 1: delta = 1 + g^2 * 5; step 2: trace of (s0, a1) cut, delta = 2 - 0 updates (s1, a0) only
    expected = torch.tensor([[0.0, lr * (1 + g ** 2 * 5)], [lr * 2, 5.0], [0.0, 0.0]])
    torch.testing.assert_close(L.qnet.weight[0], expected)
