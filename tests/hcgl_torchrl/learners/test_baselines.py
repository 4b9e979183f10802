"""The variance-minimising baseline against hand-computed values and its defining property."""
import torch

from hcgl_torchrl.learners.baselines import optimal_baseline, safe_ratio


def test_baseline_by_hand_and_zero_scores():
    s = torch.tensor([[[1.0, 2.0, 0.0], [3.0, 0.0, 0.0]]], dtype=torch.float64)     # [R=1, n=2, P=3]
    J = torch.tensor([[[2.0], [4.0]]], dtype=torch.float64)                         # [R, n, 1]
    # b_0 = (1*2 + 9*4) / (1 + 9) = 3.8; b_1 = (4*2) / 4 = 2; b_2: no score, 0 (not 0/0)
    assert optimal_baseline(s, J).tolist() == [[3.8, 2.0, 0.0]]
    assert safe_ratio(torch.tensor([1.0, 1.0, 6.0]), torch.tensor([0.0, -1.0, 3.0])).tolist() == [0.0, 0.0, 2.0]


def test_baseline_minimises_the_second_moment_of_the_estimate():
    """``b`` minimises ``sum_i s_i^2 (J_i - b)^2`` (the variance of ``g`` up to a b-free term), per component."""
    g = torch.Generator().manual_seed(0)
    s = torch.randn(2, 50, 4, generator=g, dtype=torch.float64)
    J = torch.randn(2, 50, 1, generator=g, dtype=torch.float64) * 3 + s[..., :1]
    b = optimal_baseline(s, J)
    moment = lambda b: (s ** 2 * (J - b.unsqueeze(1)) ** 2).sum(1)   # noqa: E731
    for d in (1e-3, -1e-3, 0.5, -0.5):
        assert bool((moment(b + d) > moment(b)).all())
