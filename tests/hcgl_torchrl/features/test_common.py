"""One argument order for every feature factory (sizes, then ``low, high``, then keyword-only ``dims``,
``in_dim`` and options), and a call in another order fails with an error that shows the call instead
of building another basis."""
import inspect

import pytest
import torch

from hcgl_torchrl.features import FourierBasis, GaussianRBF, PolynomialBasis, Tiles, thesis_rbf_scale

FACTORIES = {  # factory: the size arguments, in order
    Tiles.generate: ["n_tilings", "n_tiles"],
    GaussianRBF.generate: ["n_centers_per_dim"],
    FourierBasis.generate: ["max_frequency"],
    PolynomialBasis.generate: ["max_degree"],
}


@pytest.mark.parametrize("factory, sizes", FACTORIES.items(), ids=lambda v: getattr(v, "__qualname__", ""))
def test_sizes_then_box_then_keyword_only(factory, sizes):
    params = inspect.signature(factory).parameters
    positional = [n for n, p in params.items() if p.kind is p.POSITIONAL_OR_KEYWORD]
    assert positional == [*sizes, "low", "high"]
    assert {"dims", "in_dim"} <= {n for n, p in params.items() if p.kind is p.KEYWORD_ONLY}


def test_the_same_basis_from_each_factory_in_the_one_order():
    """Each factory's first row / count, derived by hand from its definition."""
    low, high = [0.0, -1.0], [2.0, 1.0]
    assert Tiles.generate(1, [2, 4], low, high).n_features == 8
    assert GaussianRBF.generate([3, 2], low, high, margin=0.0).centers[:2].tolist() == [[0.0, -1.0], [0.0, 1.0]]
    assert FourierBasis.generate(1, low, high).frequencies.tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]
    p = PolynomialBasis.generate(1, low, high)                    # 1, x1, x2 after mapping the box to [-1, 1]
    torch.testing.assert_close(p(torch.tensor([2.0, 0.0], dtype=torch.float64)),
                               torch.tensor([1.0, 1.0, 0.0], dtype=torch.float64))
    torch.testing.assert_close(thesis_rbf_scale([2, 4], low=low, high=high),
                               torch.tensor([4 / 8, 4 / 64], dtype=torch.float64))


@pytest.mark.parametrize("call, message", [
    # FourierBasis.generate(low, high, max_frequency): the box where the size goes
    (lambda: FourierBasis.generate([0.0, 0.0], [1.0, 1.0], 2),
     r"max_frequency must be an integer >= 0, got \[0\.0, 0\.0\]"),
    # ... with a scalar box it used to pass every check: max_frequency=0 over [1, 3]
    (lambda: FourierBasis.generate(0, 1, 3), r"low and high must be a sequence .* got low=1, high=3"),
    (lambda: FourierBasis.generate(0.0, 1.0, 3), r"max_frequency must be an integer"),
    # PolynomialBasis.generate(max_degree, input_size, ...): the size where low goes
    (lambda: PolynomialBasis.generate(2, 3), r"give both low and high .* got low=3, high=None"),
    (lambda: PolynomialBasis.generate(2, 3, 4), r"low and high must be a sequence"),
    # a scalar box in the factories whose order stays
    (lambda: GaussianRBF.generate(5, -3.0, 3.0), r"low and high must be a sequence"),
    (lambda: Tiles.generate(2, 3, 0.0, [1.0]), r"low must be a sequence .* got low=0\.0"),
])
def test_an_argument_in_another_position_shows_the_call(call, message):
    with pytest.raises(ValueError, match=message) as err:
        call()
    assert "the call is " in str(err.value) and ".generate(" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("call", [
    lambda: PolynomialBasis.generate(2, 2, [-1.0, -1.0], [1.0, 1.0]),   # old (max_degree, input_size, low, high)
    lambda: PolynomialBasis.generate(2, input_size=2),                   # input_size is in_dim now
    lambda: FourierBasis.generate(2, [0.0], [1.0], [0]),                 # dims is keyword-only
    lambda: Tiles.generate(2, 3, [0.0], [1.0], False),                   # so are the options
    lambda: GaussianRBF.generate(3, [0.0], [1.0], None, 1),
    lambda: thesis_rbf_scale([-3, -3], [3, 3], 5),                       # old (low, high, n_centers)
])
def test_positions_past_the_box_are_refused_by_python(call):
    with pytest.raises(TypeError):
        call()


def test_the_docs_example_prints_what_docs_learners_md_says():
    """docs/learners.md, "Features": its snippet runs as written and prints its ``prints`` block
    (5*5*8 = 200 tiles, 3*3*6 = 54 RBFs, 11^2 = 121 frequency vectors, C(2 + 2, 2) = 6 monomials)."""
    import contextlib
    import io
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[3] / "docs" / "learners.md").read_text()
    section = text[text.index("## Features (`hcgl_torchrl.features`)"):]
    section = section[:section.index("\n## ", 1)]
    code = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    printed = re.findall(r"prints\n\n```\n(.*?)```", section, re.S)[0]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/learners.md", "exec"), {"__name__": "docs_example"})
    assert out.getvalue() == printed == ("Tiles 4 200\nGaussianRBF 4 54\nFourierBasis 2 121\nPolynomialBasis 2 6\n"
                                         "torch.Size([3, 2, 1])\n")
