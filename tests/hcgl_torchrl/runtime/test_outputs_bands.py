"""Learning-curve bands (``J.png``/``L.png``, the overlay tool): 95% confidence band of the mean from
Student's t with n - 1 degrees of freedom, no band for one run."""
import math

import pytest
import torch

from hcgl_torchrl.runtime.outputs import t_band

T975_2 = 4.302652729749462     # t_{0.975, 2}, from tables (scipy.stats.t.ppf(0.975, 2))


def test_band_of_three_runs_uses_t_with_two_degrees_of_freedom():
    vals = torch.tensor([[1.0, 2.0, 6.0], [0.0, 0.0, 3.0]], dtype=torch.float64)   # [epochs, runs]
    sd = torch.tensor([math.sqrt(((1 - 3) ** 2 + (2 - 3) ** 2 + (6 - 3) ** 2) / 2), math.sqrt((1 + 1 + 4) / 2)],
                      dtype=torch.float64)
    half = t_band(vals, dim=1)
    assert half.tolist() == pytest.approx((T975_2 * sd / math.sqrt(3)).tolist(), rel=1e-9)


def test_one_run_has_no_band():
    assert t_band(torch.tensor([[1.0], [2.0]]), dim=1) is None


def test_overlay_curve_uses_the_same_band(tmp_path):
    from hcgl_torchrl.runtime.overlay import read_curve

    (tmp_path / "metrics.csv").write_text("run,epoch,J,L\n0,0,1,0\n1,0,2,0\n2,0,6,0\n0,1,5,0\n")
    epochs, mean, half = read_curve(tmp_path)
    assert epochs == [0, 1] and mean == [3.0, 5.0]
    assert half[0] == pytest.approx(T975_2 * math.sqrt(7) / math.sqrt(3), rel=1e-9) and math.isnan(half[1])
