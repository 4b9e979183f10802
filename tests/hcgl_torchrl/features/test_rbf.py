"""Gaussian RBFs (thesis §3.11.2) with the thesis width rule sigma_i = (max x_i - min x_i)^2 / n_i^3.

The thesis's sigma_i divides the squared distance, so the standard deviation is s = sqrt(sigma_i / 2):
for 3 centres over [0, 1], sigma = 1/27 and s^2 = 1/54.
"""
import io
import math

import pytest
import torch

from hcgl_torchrl.blocks import FunctionBlock
from hcgl_torchrl.features import GaussianRBF, thesis_rbf_scale

S2 = 1 / 54  # s^2 for n = 3 over a unit range


def g(x, c, s2=S2):
    return math.exp(-(x - c) ** 2 / (2 * s2))


def test_three_rbf_line_on_the_box_edges():
    rbf = GaussianRBF.generate(3, [0.0], [1.0], margin=0.0)
    torch.testing.assert_close(rbf.centers, torch.tensor([[0.0], [0.5], [1.0]], dtype=torch.float64))
    torch.testing.assert_close(rbf.scale, torch.tensor([1 / 27], dtype=torch.float64))
    torch.testing.assert_close(rbf.sigma, torch.tensor([math.sqrt(S2)], dtype=torch.float64))
    x = torch.tensor([[0.0], [0.25], [0.5], [0.8]], dtype=torch.float64)
    expected = torch.tensor([[1.0, g(0, 0.5), g(0, 1)],
                             [g(0.25, 0), g(0.25, 0.5), g(0.25, 1)],   # exp(-1.6875), exp(-1.6875), exp(-15.1875)
                             [g(0.5, 0), 1.0, g(0.5, 1)],              # exp(-6.75), 1, exp(-6.75)
                             [g(0.8, 0), g(0.8, 0.5), g(0.8, 1)]], dtype=torch.float64)
    torch.testing.assert_close(rbf(x), expected)
    assert math.isclose(expected[1, 0].item(), math.exp(-1.6875))


def test_default_grid_is_the_thesis_code_layout():
    # thesis-era MushroomRL uniform_grid: linspace(low - 0.1 m, high + 0.1 m, n), m = range / n
    rbf = GaussianRBF.generate([3], [0.0], [1.0])
    torch.testing.assert_close(rbf.centers.squeeze(-1), torch.tensor([-1 / 30, 0.5, 31 / 30], dtype=torch.float64))
    torch.testing.assert_close(rbf(torch.tensor([0.0])), torch.tensor([g(0, -1 / 30), g(0, 0.5), g(0, 31 / 30)]))


def test_two_d_grid_order_and_values():
    # n = (2, 3) over [0, 2] x [0, 3]: scales 2^2 / 2^3 = 0.5 and 3^2 / 3^3 = 1/3; centres last dim fastest
    rbf = GaussianRBF.generate([2, 3], [0.0, 0.0], [2.0, 3.0], margin=0.0)
    torch.testing.assert_close(rbf.centers, torch.tensor([[0, 0], [0, 1.5], [0, 3], [2, 0], [2, 1.5], [2, 3]],
                                                         dtype=torch.float64))
    torch.testing.assert_close(rbf.scale, torch.tensor([0.5, 1 / 3], dtype=torch.float64))
    out = rbf(torch.tensor([1.0, 1.5], dtype=torch.float64))
    # exp(-(1^2 / 0.5 + dy^2 * 3)): dy = 1.5, 0, 1.5 for both x-centres
    e = [math.exp(-(2 + 6.75)), math.exp(-2), math.exp(-(2 + 6.75))]
    torch.testing.assert_close(out, torch.tensor(e + e, dtype=torch.float64))


def test_single_centre_constant_feature_and_dims():
    rbf = GaussianRBF.generate([1, 2], [0.0, -1.0], [4.0, 1.0], dims=[2, 0], in_dim=3, constant=True, margin=0.0)
    # n = 1: centre at the midpoint 2, scale 4^2 / 1 = 16; n = 2: centres -1, 1, scale 2^2 / 8 = 0.5
    torch.testing.assert_close(rbf.scale, torch.tensor([16.0, 0.5], dtype=torch.float64))
    assert rbf.n_features == 3 and rbf.size == 3 and rbf.in_dim == 3
    x = torch.tensor([1.0, 99.0, 0.0])  # reads (x[2], x[0]) = (0, 1)
    torch.testing.assert_close(rbf(x), torch.tensor([1.0, math.exp(-(4 / 16 + 4 / 0.5)), math.exp(-4 / 16)]))


def test_thesis_grids_sizes():
    assert GaussianRBF.generate([3, 3, 6, 2], [0, 0, -math.pi, -1], [150, 150, math.pi, 1]).n_features == 108  # §5.6.3
    assert GaussianRBF.generate(5, [-3, -3], [3, 3]).n_features == 25  # §5.6.2
    torch.testing.assert_close(thesis_rbf_scale(5, low=[-3, -3], high=[3, 3]),
                               torch.tensor([36 / 125] * 2, dtype=torch.float64))


def test_batch_shape_dtype_block_and_save_load():
    rbf = GaussianRBF.generate([3, 4], [0.0, 0.0], [1.0, 1.0])
    x = torch.rand(3, 5, 2, dtype=torch.float64)
    out = rbf(x)
    assert out.shape == (3, 5, 12) and out.dtype == torch.float64
    assert rbf(x.float()).dtype == torch.float32
    assert ((out > 0) & (out <= 1)).all()
    assert FunctionBlock(rbf, in_dim=rbf.in_dim).dry_run_out_dim([2], torch.float32) == 12
    buf = io.BytesIO()
    torch.save(rbf.state_dict(), buf)
    buf.seek(0)
    fresh = GaussianRBF.generate([4, 3], [5.0, 5.0], [9.0, 9.0])  # another grid: derived buffers are rebuilt
    fresh.load_state_dict(torch.load(buf))
    torch.testing.assert_close(fresh(x), out)
    scattered = GaussianRBF(torch.rand(12, 2, dtype=torch.float64), 0.3)  # not a grid: the direct path
    fresh.load_state_dict(scattered.state_dict())
    assert fresh._axis_sizes is None
    torch.testing.assert_close(fresh(x), scattered(x))


@pytest.mark.parametrize("call, name", [
    (lambda: GaussianRBF.generate(0, [0.0], [1.0]), "n_centers_per_dim"),
    (lambda: GaussianRBF.generate([3, 3], [0.0], [1.0]), "n_centers_per_dim"),
    (lambda: GaussianRBF.generate(3, [1.0], [1.0]), "high must exceed low"),
    (lambda: GaussianRBF.generate(3, [0.0], [float("inf")]), "high"),
    (lambda: GaussianRBF.generate(3, [0.0], [1.0], margin=-0.1), "margin"),
    (lambda: GaussianRBF.generate(3, [0.0], [1.0], constant=1), "constant"),
    (lambda: GaussianRBF.generate(3, [0.0], [1.0], dims=[0, 1]), "dims"),
    (lambda: GaussianRBF(torch.zeros(3, 2), [1.0, 0.0]), "scale"),
    (lambda: GaussianRBF(torch.zeros(3, 2), [1.0, 1.0, 1.0]), "scale"),
    (lambda: GaussianRBF(torch.zeros(0, 2), 1.0), "centers"),
])
def test_bad_arguments(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_arbitrary_centres_and_per_centre_scales():
    # not a grid: the direct formula; centre (0, 0) with scales (1, 2), centre (1, 2) with (0.5, 0.5)
    rbf = GaussianRBF([[0.0, 0.0], [1.0, 2.0]], [[1.0, 2.0], [0.5, 0.5]])
    assert rbf._axis_sizes is None
    torch.testing.assert_close(rbf(torch.tensor([1.0, 1.0])), torch.tensor([math.exp(-1.5), math.exp(-2.0)]))
    # the same 2 x 3 grid listed in another order takes the direct path and gives the permuted values
    grid = GaussianRBF.generate([2, 3], [0.0, 0.0], [2.0, 3.0])
    perm = torch.tensor([5, 0, 3, 1, 4, 2])
    shuffled = GaussianRBF(grid.centers[perm], grid.scale)
    assert grid._axis_sizes == [2, 3] and shuffled._axis_sizes is None
    x = torch.rand(7, 2, dtype=torch.float64) * 3
    torch.testing.assert_close(shuffled(x), grid(x)[:, perm])


def test_far_values_are_floored_in_the_normal_range():
    rbf = GaussianRBF([[0.0]], 1.0)  # exp(-x^2)
    x = torch.tensor([[8.0], [9.5], [30.0]])  # exp(-64) = 1.6e-28; exp(-90.25), exp(-900) are floored at exp(-80)
    out = rbf(x)
    assert out[0].item() == pytest.approx(math.exp(-64), rel=1e-5)
    assert out[1].item() == out[2].item() == pytest.approx(math.exp(-80), rel=1e-5)
    out = rbf(x.double())
    assert out[1].item() == pytest.approx(math.exp(-90.25), rel=1e-12) and out[2].item() == math.exp(-700)


def test_gradient_matches_finite_differences():
    for rbf in (GaussianRBF.generate([3, 4], [0.0, 0.0], [1.0, 1.0]),
                GaussianRBF([[0.0, 0.0], [1.0, 2.0]], [[1.0, 2.0], [0.5, 0.5]])):
        x = torch.rand(3, 2, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(rbf, (x,))
