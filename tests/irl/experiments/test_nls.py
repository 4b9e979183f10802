"""The NLS experiment (§5.6.2): the Hessian-constrained reward's feature-expectation error is below the
plain one's."""
import pytest

from irl_helpers import run_train


@pytest.mark.slow
def test_hessian_beats_plain_on_feature_expectations(tmp_path):
    s = run_train(["+exp=irl_nls", "irl.counts=[100,1000]", "irl.repetitions=10"], tmp_path)
    fe = s["results"]["mean_feature_error"]
    assert all(h < p for h, p in zip(fe["some_irl_hessian"], fe["some_irl"])), fe
    assert all(c < p for c, p in zip(fe["some_irl_curvature"], fe["some_irl"])), fe
    st = s["results"]["constraint_status"]["some_irl_hessian"]
    assert all(v["ok"] + v["relaxed"] + v["failed"] == 10 for v in st.values())
    for f in ("nls_feature_error.png", "nls_weight_error.png", "nls_reward_maps.png"):
        assert (tmp_path / f).is_file()


def test_raise_policy_surfaces_the_solver_message(tmp_path):
    from irl import IRLSolverError

    with pytest.raises(IRLSolverError, match="Hessian constraint"):
        run_train(["+exp=irl_nls", "irl.counts=[10]", "irl.repetitions=3", "irl.imitator.n=[5,5]",
                   "irl.imitator.rollouts=1", "irl.constraints.hessian.eps=1000", "irl.constraints.on_infeasible=raise",
                   "irl.methods=[some_irl_hessian]"], tmp_path)
    assert not any(tmp_path.iterdir())                          # nothing written
