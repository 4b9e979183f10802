"""policies.base.per_run_linear: each row times its own run's weights, by hand, on both of its paths."""
import pytest
import torch

from hcgl_torchrl.policies import base

PHI = torch.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], dtype=torch.float64)
# run 0 picks feature 0 and twice feature 1; run 1 minus feature 1 and the sum
W = torch.tensor([[[1.0, 0.0], [0.0, 2.0]], [[0.0, 1.0], [-1.0, 1.0]]], dtype=torch.float64)
RUNS = torch.tensor([0, 1, 1])
# row 0 (run 0): (1, 2*2); row 1 (run 1): (-4, 3+4); row 2 (run 1): (-6, 5+6)
EXPECTED = [[1.0, 4.0], [-4.0, 7.0], [-6.0, 11.0]]


@pytest.mark.parametrize("gemm_columns", [0, 16], ids=["gather", "gemm"])
def test_per_run_linear_by_hand(monkeypatch, gemm_columns):
    monkeypatch.setattr(base, "PER_RUN_GEMM_MAX_COLUMNS", gemm_columns)
    assert base.per_run_linear(PHI, W, RUNS).tolist() == EXPECTED


def test_per_run_linear_one_run():
    assert base.per_run_linear(PHI, W[:1], torch.zeros(3, dtype=torch.long)).tolist() == [[1.0, 4.0], [3.0, 8.0],
                                                                                         [5.0, 12.0]]
