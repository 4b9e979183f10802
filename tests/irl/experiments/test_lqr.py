"""The thesis's LQR protocol (§5.6.1): 20 repetitions per N in {10, ..., 1000}, 2-D and 3-D."""
import pytest

from irl_helpers import run_train


@pytest.mark.slow
def test_thesis_protocol_expectations(tmp_path):
    """SOME-IRL (known distribution) below 0.02 / 0.03 at N = 100, below GIRL at every N; MAP not worse
    than MLE with stochastic experts (paired data; 2% or 1e-4 slack for round-off-level ties).  EM-IRL
    is left out to keep the test short (it runs in the default experiment)."""
    s = run_train(["+exp=irl_lqr", "irl.methods=[some_irl,girl,some_irl_mle,some_irl_map]"], tmp_path)
    assert s["repetitions"] == 20 and s["counts"] == [10, 20, 50, 100, 200, 500, 1000]
    P = s["results"]["problems"]
    assert P["2d"]["error"]["some_irl"]["100"]["mean"] < 0.02
    assert P["3d"]["error"]["some_irl"]["100"]["mean"] < 0.03
    for tag, p in P.items():
        m = p["mean_error"]
        assert all(a < b for a, b in zip(m["some_irl"], m["girl"])), (tag, m)
        assert all(b <= 1.02 * a + 1e-4 for a, b in zip(m["some_irl_mle"], m["some_irl_map"])), (tag, m)
        assert max(m["some_irl"][-3:]) < 0.01                     # the bias floor: a few 1e-3
    for f in ("summary.json", "config.yaml", "lqr_2d_some_irl_vs_girl.png", "lqr_3d_mle_vs_map.png"):
        assert (tmp_path / f).is_file(), f


def test_uniform_start_variant_runs(tmp_path):
    s = run_train(["+exp=irl_lqr", "irl.counts=[10]", "irl.repetitions=2", "irl.dims=[3]", "irl.start=uniform",
                   "irl.methods=[some_irl,some_irl_map]"], tmp_path)
    e = s["results"]["problems"]["3d"]["error"]
    assert set(e) == {"some_irl", "some_irl_map"} and e["some_irl"]["10"]["n"] == 2
    assert s["settings"]["start"] == "uniform"
