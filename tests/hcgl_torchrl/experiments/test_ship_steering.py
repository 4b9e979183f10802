"""The ship-steering HCGL agent of thesis §4.3.1 (Fig. 4.1): its settings, and one learning step of
both its learners on a fixed batch, checked against the thesis formulas written out by hand.

The trace: 2 runs x 4 envs of the small field, 30 control steps from ``(30, 75)`` heading towards
the left border (some ships turn back in time, some leave the field: the returns differ), C_L's
induced episodes cut at 10 decisions.  Each learner's induced data is recorded as it reaches the
learner; from it the test recomputes, with plain loops over episodes and decisions:

* C_H (GPOMDP, §3.10, on ``u ~ N(mu, diag(sigma^2))``, ``theta = (mu, sigma)``): the score
  ``d/dmu = z / sigma^2``, ``d/dsigma = -1/sigma + z^2 / sigma^3`` (``z = u - mu``), the estimate
  ``g = 1/n sum_i sum_j c_ij (r_ij - b_j)`` with ``c_ij = sum_{t<=j} psi_it`` and the per-decision,
  per-component baseline ``b_j = sum_i c_ij^2 r_ij / sum_i c_ij^2``;
* C_L (PGPE, §2.1, ``k ~ N(mu, sigma^2)``): the score of the drawn ``k``, ``J_i = sum_t 0.99^t r_it``,
  ``g = 1/n sum_i s_i (J_i - b)``, ``b = sum_i s_i^2 J_i / sum_i s_i^2`` per component;
* both: the adaptive step of §3.9.1, ``Delta = sqrt(eps / g'g) g`` (``||Delta||^2 = eps``).

The rewards the learners see are checked against closed forms of the graph's definitions: R_gamma
over a decision of ``m`` env steps of reward -1 is ``-(1 - 0.99^m) / (1 - 0.99)`` (the last step -100
when the ship leaves the field), R_L is the cosine of the next heading error.
"""
import math
from collections import defaultdict

import pytest
import torch

from envs import ShipSteeringEnv
from hcgl_torchrl.experiments.ship_steering import hcgl_agent

R, E, H, LOW_HORIZON = 2, 4, 30, 10
GAMMA = 0.99
MU_H, SIGMA_H, EPS_H = torch.tensor([75.0, 75.0], dtype=torch.float64), 40.0, 10.0   # ShipHigh defaults
MU_L, SIGMA_L, EPS_L = 0.0, 0.3, 5e-4                                                 # ShipLow (sigma raised)
N_HIGH, N_LOW = E, 12  # complete induced episodes per run in the trace: one env episode per env, 12 of C_L


@pytest.mark.parametrize("mode", ["discounted", "episode_discounted"])
def test_high_reward_mode_reaches_the_accumulator(mode):
    g = hcgl_agent(runs=2, high={"reward": mode, "fit_every": 80})
    acc = g.blocks["R_gamma"]
    assert acc.mode == mode and acc.gamma == pytest.approx(0.99)
    assert g.blocks["C_H"].learner.n_episodes == 80


def test_bad_high_reward_names_the_key():
    with pytest.raises(ValueError, match=r"`agent\.high\.reward` = 'mean' is not allowed: expected one of discounted, episode_discounted"):
        hcgl_agent(high={"reward": "mean"})


@pytest.fixture(scope="module")
def trace():
    """Run the Fig. 4.1 agent once and record what each learner is given; ``stats`` of the update."""
    agent = hcgl_agent(runs=R, seed=0, high={"fit_every": N_HIGH},
                       low={"fit_every": N_LOW, "horizon": LOW_HORIZON, "sigma": SIGMA_L})
    env = ShipSteeringEnv([R, E], seed=0, horizon=H, start_state=(30.0, 75.0, -math.pi / 2, 0.0))
    pol = agent.compile(env=env)
    seen = defaultdict(list)
    for name in ("C_H", "C_L"):
        learner = pol.blocks[name].learner
        observe = learner.observe
        learner.observe = lambda data, observe=observe, name=name: seen[name].append(data) or observe(data)
    batch = pol.wrap_env(env).rollout(H, pol, break_when_any_done=False)
    stats = pol.learn(batch)
    assert {k: len(v) for k, v in seen.items()} == {"C_H": 1, "C_L": 1}
    return {name: data[0] for name, data in seen.items()}, stats, pol


def complete_episodes(data):
    """``{run: [[transition index, ...] in decision order, ...]}`` of the complete induced episodes."""
    tr, ep = data.transitions, data.episodes
    rows = defaultdict(list)
    for i in range(len(tr)):
        rows[int(tr["run"][i]), int(tr["batch_index"][i, 1]), int(tr["episode"][i])].append(i)
    out = defaultdict(list)
    for p in range(len(ep)):
        key = (int(ep["run"][p]), int(ep["batch_index"][p, 1]), int(ep["episode"][p]))
        idx = sorted(rows[key], key=lambda i: int(tr["step"][i]))
        assert [int(tr["step"][i]) for i in idx] == list(range(int(ep["length"][p]))), key
        out[key[0]].append(idx)
    return out


def adaptive_step(g, eps):
    return math.sqrt(eps / float(g @ g)) * g


def gaussian_score(z, sigma):
    """d/dmu and d/dsigma of log N(mu + z; mu, sigma^2) per component."""
    return torch.cat([z / sigma ** 2, -1.0 / sigma + z ** 2 / sigma ** 3])


def test_trace_rewards_and_actions_are_the_graphs_definitions(trace):
    seen, _, _ = trace
    high, low = seen["C_H"].transitions, seen["C_L"].transitions
    for i in range(len(high)):
        m, r = int(high["n_steps"][i]), float(high["reward"][i])
        if bool(high["terminated"][i]):       # m - 1 steps of -1, then -100 for leaving the field
            expected = -(1 - GAMMA ** (m - 1)) / (1 - GAMMA) - 100.0 * GAMMA ** (m - 1)
        else:
            expected = -(1 - GAMMA ** m) / (1 - GAMMA)
        assert r == pytest.approx(expected, rel=1e-12), (i, m)
    assert bool(high["terminated"].any()) and not bool(high["terminated"].all())
    k = low["policy", "theta"][:, 0]
    torch.testing.assert_close(low["action"][:, 0], k.abs() * low["state"][:, 0], rtol=1e-12, atol=0)
    torch.testing.assert_close(low["reward"][:, 0], torch.cos(low["next_state"][:, 0]), rtol=1e-12, atol=0)
    for idx in sum(complete_episodes(seen["C_L"]).values(), []):   # k is drawn once per C_L episode
        assert len({float(k[i]) for i in idx}) == 1


def test_one_gpomdp_update_of_c_h_by_hand(trace):
    seen, stats, pol = trace
    tr, by_run = seen["C_H"].transitions, complete_episodes(seen["C_H"])
    expected, grads = [], []
    for run in range(R):
        episodes = by_run[run]
        assert len(episodes) == N_HIGH
        psi = [[gaussian_score(tr["action"][i] - MU_H, SIGMA_H) for i in ep] for ep in episodes]
        rew = [[float(tr["reward"][i]) for i in ep] for ep in episodes]       # C_H's own gamma is 1
        c = [[sum(p[:j + 1]) for j in range(len(p))] for p in psi]
        g = torch.zeros(4, dtype=torch.float64)
        for j in range(max(len(p) for p in psi)):
            live = [i for i in range(len(psi)) if len(psi[i]) > j]
            num = sum(c[i][j] ** 2 * rew[i][j] for i in live)
            den = sum(c[i][j] ** 2 for i in live)
            b = torch.where(den > 0, num / den, torch.zeros_like(den))
            for i in live:
                g += c[i][j] * (rew[i][j] - b)
        g /= len(psi)
        assert float(g.norm()) > 1e-3          # the returns differ: a real gradient, not round-off
        grads.append(g)
        expected.append(torch.cat([MU_H, torch.full((2,), SIGMA_H, dtype=torch.float64)]) + adaptive_step(g, EPS_H))
    new = pol.blocks["C_H"].learner.policy.get_params()
    torch.testing.assert_close(new, torch.stack(expected), rtol=1e-10, atol=1e-10)
    s = stats["C_H"]
    assert s["updated"].all()
    torch.testing.assert_close(s["grad_norm"], torch.stack([g.norm() for g in grads]), rtol=1e-10, atol=0)
    torch.testing.assert_close(s["delta_norm"], torch.full((R,), math.sqrt(EPS_H), dtype=torch.float64))


def test_one_pgpe_update_of_c_l_by_hand(trace):
    seen, stats, pol = trace
    tr, by_run = seen["C_L"].transitions, complete_episodes(seen["C_L"])
    expected, grads = [], []
    for run in range(R):
        episodes = by_run[run]
        assert len(episodes) == N_LOW
        s = [gaussian_score(tr["policy", "theta"][ep[0]] - MU_L, SIGMA_L) for ep in episodes]
        J = [sum(GAMMA ** t * float(tr["reward"][i]) for t, i in enumerate(ep)) for ep in episodes]
        den = sum(si ** 2 for si in s)
        b = sum(si ** 2 * Ji for si, Ji in zip(s, J)) / den
        g = sum(si * (Ji - b) for si, Ji in zip(s, J)) / len(s)
        assert float(g.norm()) > 1e-3
        grads.append(g)
        expected.append(torch.tensor([MU_L, SIGMA_L], dtype=torch.float64) + adaptive_step(g, EPS_L))
    new = pol.blocks["C_L"].learner.distribution.get_params()
    torch.testing.assert_close(new, torch.stack(expected), rtol=1e-10, atol=1e-12)
    st = stats["C_L"]
    assert st["updated"].all()
    torch.testing.assert_close(st["grad_norm"], torch.stack([g.norm() for g in grads]), rtol=1e-10, atol=0)
    torch.testing.assert_close(st["step_size"], torch.stack([math.sqrt(EPS_L) / g.norm() for g in grads]),
                               rtol=1e-10, atol=0)
