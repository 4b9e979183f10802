"""REINFORCE on a tiny fixed batch against a step computed by hand (scores, returns, the component-wise
baseline, the gradient and both step rules), run by run; the buffer's per-episode score sums against
the dense ``[R, n, T, P]`` scores they replace."""
import torch
from tensordict import TensorDict

from hcgl_torchrl.induced import InducedData
from hcgl_torchrl.learners import ENAC, REINFORCE, AdaptiveStep, EpisodeBuffer, FixedStep
from hcgl_torchrl.policies import GaussianPolicy

GAMMA, STD = 0.5, 0.5

# run 0: episode 0 = two steps, episode 1 = one step; x [2], u [1], r.  Run 1: the same with rewards x 2.
EPISODES = [[((1.0, 0.0), 0.5, 1.0), ((0.0, 1.0), -0.25, 2.0)], [((1.0, 1.0), 0.25, -1.0)]]


def _data(scale=(1.0, 2.0)):
    """InducedData of EPISODES in every run (run r's rewards times scale[r]), as the runner lays it out."""
    rows, eps = [], []
    for r, s in enumerate(scale):
        for e, ep in enumerate(EPISODES):
            for t, (x, u, rew) in enumerate(ep):
                rows.append((r, e, t, x, u, s * rew, t == len(ep) - 1))
            eps.append((r, e, len(ep), sum(GAMMA ** t * s * step[2] for t, step in enumerate(ep))))
    M, P = len(rows), len(eps)
    f = torch.zeros(M, dtype=torch.bool)
    tr = TensorDict({
        "batch_index": torch.tensor([[r, e] for r, e, *_ in rows]), "run": torch.tensor([r for r, *_ in rows]),
        "t": torch.tensor([t for _, _, t, *_ in rows]), "step": torch.tensor([t for _, _, t, *_ in rows]),
        "state": torch.tensor([x for *_, x, _, _, _ in rows], dtype=torch.float64),
        "action": torch.tensor([[u] for *_, u, _, _ in rows], dtype=torch.float64),
        "reward": torch.tensor([[rew] for *_, rew, _ in rows], dtype=torch.float64),
        "next_state": torch.zeros(M, 2, dtype=torch.float64), "local_terminal": f, "terminated": f,
        "truncated": torch.tensor([last for *_, last in rows]), "last": torch.tensor([last for *_, last in rows]),
        "n_steps": torch.ones(M, dtype=torch.long), "episode": torch.zeros(M, dtype=torch.long),
    }, batch_size=[M])
    g = torch.zeros(P, dtype=torch.bool)
    ep = TensorDict({
        "batch_index": torch.tensor([[r, e] for r, e, *_ in eps]), "run": torch.tensor([r for r, *_ in eps]),
        "episode": torch.zeros(P, dtype=torch.long), "return": torch.tensor([j for *_, j in eps], dtype=torch.float64),
        "length": torch.tensor([n for _, _, n, _ in eps]), "terminated": g, "truncated": ~g, "local_terminal": g,
    }, batch_size=[P])
    return InducedData("C", tr, ep)


def _policy():
    # mean W'x = 0 at W = 0: psi_t = x_t u_t / std^2 = 4 x_t u_t
    return GaussianPolicy(2, 1, std=STD, n_runs=2, seed=0)


def test_reinforce_step_by_hand():
    # run 0: psi = (2, 0), (0, -1) | (1, 1), so S = [(2, -1), (1, 1)]; J = [1 + 0.5 * 2, -1] = [2, -1]
    # b_k = sum_i S_ik^2 J_i / sum_i S_ik^2 = [(4 * 2 - 1) / 5, (2 - 1) / 2] = [1.4, 0.5]
    # g_k = 1/2 sum_i S_ik (J_i - b_k) = [(2 * 0.6 + 1 * -2.4) / 2, (-1 * 1.5 + 1 * -1.5) / 2] = [-0.6, -1.5]
    # run 1: every return doubled, so b and g double: g = [-1.2, -3]
    pol = _policy()
    learner = REINFORCE(pol, n_episodes=2, step=FixedStep(1.0), gamma=GAMMA)
    stats = learner.observe(_data())
    expected = torch.tensor([[-0.6, -1.5], [-1.2, -3.0]], dtype=torch.float64)
    assert torch.allclose(pol.get_params(), expected)
    assert torch.allclose(stats["J"], torch.tensor([0.5, 1.0], dtype=torch.float64))
    assert torch.allclose(stats["grad_norm"], expected.norm(dim=-1))
    # the adaptive step: sqrt(eps / g'g) g with g'g = 2.61 (run 0), eps = 0.29: a third of g, in both runs
    pol = _policy()
    REINFORCE(pol, n_episodes=2, step=AdaptiveStep(0.29), gamma=GAMMA).observe(_data())
    third = torch.tensor([-0.2, -0.5], dtype=torch.float64)
    assert torch.allclose(pol.get_params(), third.expand(2, 2))


def test_summed_scores_equal_the_dense_scores():
    # the buffer's per-episode sums (REINFORCE's and eNAC's summed_fields) against the dense scores
    # masked and summed over T: the stock path they replace
    data = _data((1.0, -3.0))
    for cls in (REINFORCE, ENAC):
        learner = cls(_policy(), n_episodes=2, step=1.0, gamma=GAMMA)
        fast = learner.ingest(data)
        stock = EpisodeBuffer(2, 2, GAMMA)
        stock.add(data, learner.transition_fields(data.transitions))
        dense = stock.pop()
        assert "score" in fast.sums and "score" not in fast.fields and "score" in dense.fields
        assert fast.sums["score"].shape == (2, 2, 2) and dense.fields["score"].shape == (2, 2, 2, 2)
        assert torch.allclose(fast.sums["score"], (dense.fields["score"] * dense.mask.unsqueeze(-1)).sum(2))
        assert torch.allclose(learner.estimate(fast), learner.estimate(dense), atol=1e-12)
