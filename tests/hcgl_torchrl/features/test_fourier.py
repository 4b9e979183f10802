"""Fourier basis (thesis §3.11.3): cos(pi c^T x_norm), c in {0..n}^d."""
import math

import pytest
import torch

from hcgl_torchrl.blocks import FunctionBlock
from hcgl_torchrl.features import FourierBasis

R = math.sqrt(2) / 2

# §3.11.3, n = 2, two state variables: c_0 .. c_8
THESIS_C = [[0, 0], [0, 1], [0, 2], [1, 0], [1, 1], [1, 2], [2, 0], [2, 1], [2, 2]]


def test_thesis_frequency_set_and_values():
    f = FourierBasis.generate(2, [0.0, 0.0], [2.0, 4.0])
    assert f.frequencies.tolist() == THESIS_C
    assert f.n_features == f.size == 9 and f.in_dim == 2
    # x = (0.5, 1) -> x_norm = (0.25, 0.25): cos(pi / 4 * (c1 + c2)), c1 + c2 = 0 1 2 1 2 3 2 3 4
    out = f(torch.tensor([0.5, 1.0], dtype=torch.float64))
    torch.testing.assert_close(out, torch.tensor([1, R, 0, R, 0, -R, 0, -R, -1], dtype=torch.float64))
    # x = (1, 1) -> x_norm = (0.5, 0.25): cos(pi * (c1 / 2 + c2 / 4))
    out = f(torch.tensor([1.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(out, torch.tensor([1, R, 0, 0, -R, -1, -1, -R, 0], dtype=torch.float64))
    torch.testing.assert_close(f(torch.tensor([0.0, 0.0])), torch.ones(9))  # at low every feature is 1


def test_one_dim_with_offset_box_and_dims():
    f = FourierBasis.generate(3, [-1.0], [3.0], dims=[1], in_dim=2)  # x_norm = (x + 1) / 4
    x = torch.tensor([[7.0, 1.0]], dtype=torch.float64)               # reads x[1] = 1 -> x_norm = 0.5
    torch.testing.assert_close(f(x), torch.tensor([[1.0, 0.0, -1.0, 0.0]], dtype=torch.float64))
    assert FourierBasis.generate(10, [0, 0], [1, 1]).n_features == 121  # the ship's low level, §4.3


def test_explicit_frequencies():
    f = FourierBasis([0.0, 0.0], [1.0, 1.0], [[1, 0], [3, 1]])
    torch.testing.assert_close(f(torch.tensor([1 / 3, 0.5], dtype=torch.float64)),
                               torch.tensor([0.5, 0.0], dtype=torch.float64))  # cos(pi/3), cos(pi * 1.5)


def test_batch_shape_dtype_and_block():
    f = FourierBasis.generate(2, [0.0, -1.0, 0.0], [1.0, 1.0, 2.0])
    x = torch.rand(4, 6, 3, dtype=torch.float64)
    out = f(x)
    assert out.shape == (4, 6, 27) and out.dtype == torch.float64
    assert f(x.float()).dtype == torch.float32
    torch.testing.assert_close(out[..., 0], torch.ones(4, 6, dtype=torch.float64))
    assert FunctionBlock(f, in_dim=f.in_dim).dry_run_out_dim([3], torch.float32) == 27


@pytest.mark.parametrize("call, name", [
    (lambda: FourierBasis.generate(-1, [0.0], [1.0]), "max_frequency"),
    (lambda: FourierBasis.generate(2.5, [0.0], [1.0]), "max_frequency"),
    (lambda: FourierBasis.generate(2, [0.0, 0.0], [1.0, 0.0]), "high must exceed low"),
    (lambda: FourierBasis.generate(2, [0.0, 0.0], [1.0, 1.0, 1.0]), "low and high"),
    (lambda: FourierBasis.generate(2, [0.0], [1.0], dims=[0, 1]), "dims"),
    (lambda: FourierBasis([0.0, 0.0], [1.0, 1.0], [[1, 0, 0]]), "frequencies"),
    (lambda: FourierBasis([0.0, 0.0], [1.0, 1.0], [[0.5, 0]]), "frequencies"),
    (lambda: FourierBasis([0.0, 0.0], [1.0, 1.0], [[-1, 0]]), "frequencies"),
])
def test_bad_arguments(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_load_state_dict_rebuilds_the_frequencies():
    f = FourierBasis([0.0], [1.0], [[0], [1]])
    f.load_state_dict(FourierBasis([0.0], [2.0], [[2], [3]]).state_dict())  # x_norm = x / 2, c = 2, 3
    torch.testing.assert_close(f(torch.tensor([0.5], dtype=torch.float64)),
                               torch.tensor([0.0, -R], dtype=torch.float64))  # cos(pi / 2), cos(3 pi / 4)
