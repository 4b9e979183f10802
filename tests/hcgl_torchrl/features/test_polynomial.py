"""Polynomial basis (thesis §3.11.4): every monomial of total degree <= n, the constant included."""
import pytest
import torch

from hcgl_torchrl.blocks import FunctionBlock
from hcgl_torchrl.features import PolynomialBasis, monomial_exponents

# §3.11.4 lists, for x = (x1, x2) and degree 2: x1^2, x2^2, x1 x2, x1, x2, 1 (exponents of x1, x2)
THESIS_SET = {(2, 0), (0, 2), (1, 1), (1, 0), (0, 1), (0, 0)}


def test_degree_two_set_order_and_values():
    p = PolynomialBasis.generate(2, in_dim=2)
    exps = p.exponents.tolist()
    assert {tuple(e) for e in exps} == THESIS_SET
    assert exps == [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]  # 1, x1, x2, x1^2, x1 x2, x2^2
    assert p.n_features == p.size == 6 and p.in_dim == 2
    x = torch.tensor([[2.0, 3.0], [-1.5, 0.5], [0.0, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(p(x), torch.tensor([[1, 2, 3, 4, 6, 9],
                                                   [1, -1.5, 0.5, 2.25, -0.75, 0.25],
                                                   [1, 0, 0, 0, 0, 0]], dtype=torch.float64))


def test_three_variables_degree_three():
    e = monomial_exponents(2, 3).tolist()
    assert e == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1],
                 [2, 0, 0], [1, 1, 0], [1, 0, 1], [0, 2, 0], [0, 1, 1], [0, 0, 2]]
    p = PolynomialBasis.generate(3, in_dim=3)
    assert p.n_features == 20  # C(3 + 3, 3)
    out = p(torch.tensor([2.0, -1.0, 3.0]))
    assert out[-1].item() == 27.0 and out[10].item() == 8.0  # x3^3, then x1^3 opens degree 3
    assert out[12].item() == 4.0 * 3  # x1^2 x3: exponents (2, 0, 1) come after (3, 0, 0), (2, 1, 0)
    assert out[13].item() == 2.0  # x1 x2^2: (1, 2, 0)


def test_normalisation_dims_and_degree_zero():
    # x -> (x - mid) / half: low (0, -2), high (4, 2): (3, 1) -> (0.5, 0.5)
    p = PolynomialBasis.generate(2, low=[0.0, -2.0], high=[4.0, 2.0], dims=[2, 0], in_dim=3)
    x = torch.tensor([1.0, 7.0, 3.0])  # reads (x[2], x[0]) = (3, 1)
    torch.testing.assert_close(p(x), torch.tensor([1, 0.5, 0.5, 0.25, 0.25, 0.25]))
    const = PolynomialBasis.generate(0, in_dim=4)
    assert const(torch.randn(5, 4)).tolist() == [[1.0]] * 5


def test_batch_shape_dtype_and_block():
    p = PolynomialBasis.generate(3, in_dim=2)
    x = torch.randn(2, 3, 2, dtype=torch.float64)
    out = p(x)
    assert out.shape == (2, 3, 10) and out.dtype == torch.float64
    torch.testing.assert_close(out[..., 8], x[..., 0] * x[..., 1] ** 2)  # exponents (1, 2)
    assert p(x.float()).dtype == torch.float32
    assert FunctionBlock(p, in_dim=p.in_dim).dry_run_out_dim([2], torch.float32) == 10


@pytest.mark.parametrize("call, name", [
    (lambda: PolynomialBasis.generate(-1, in_dim=2), "max_degree"),
    (lambda: PolynomialBasis.generate(2), "give in_dim"),
    (lambda: PolynomialBasis.generate(2, in_dim=0), "in_dim must be an integer >= 1"),
    (lambda: PolynomialBasis.generate(2, in_dim=3, low=[0, 0], high=[1, 1]), "disagrees"),
    (lambda: PolynomialBasis.generate(2, in_dim=2, low=[0, 0]), "low and high"),
    (lambda: PolynomialBasis([[0, -1]]), "exponents"),
    (lambda: PolynomialBasis([0, 1]), "exponents"),
    (lambda: PolynomialBasis([[1, 0]], low=[0, 0, 0], high=[1, 1, 1]), "low and high"),
])
def test_bad_arguments(call, name):
    with pytest.raises(ValueError, match=name):
        call()
