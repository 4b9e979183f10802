"""Speed: SOME-IRL (phase 1 MLE + phase 2 QP) on 1000 LQR trajectories in well under a second
(bench/irl.py measures ~10 ms here; the bound leaves room for a loaded machine)."""
import time

from bench.irl import demonstrations, pipeline


def test_some_irl_on_1000_trajectories_under_one_second():
    demos, _ = demonstrations(2, 1000)
    pipeline(demos, 2)                                    # first call: cvxpy builds the problem once
    t0 = time.perf_counter()
    est = pipeline(demos, 2)
    assert time.perf_counter() - t0 < 1.0
    assert float((est.omega - est.omega.new_tensor([0.3, 0.7])).norm()) < 0.01
