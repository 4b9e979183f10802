"""The unknown-policy-model experiment (thesis §5.2.3, Fig. 5.7): closed forms of its phase 1, the
invariance that makes a richer model with PCA recover the same reward as the true model, and its
config errors."""
import pytest
import torch

from irl import Demonstrations
from irl.experiments.unknown_policy import phase1, policy_model, variant_name
from irl_helpers import lqr_rollout, run_train

TINY = ["+exp=irl_lqr_unknown_policy", "irl.dims=[2]", "irl.counts=[12,40]", "irl.repetitions=3"]


def test_degree_zero_fit_is_the_mean_action_and_degree_one_recovers_the_gains():
    """Closed forms: a constant policy's MLE is each trajectory's mean action; on noiseless diagonal
    experts the degree-1 model's MLE is [0, theta_1, 0 | 0, 0, theta_2] (constant row, then x1, x2;
    theta = vec(W) row-major)."""
    theta = torch.tensor([[-0.5, -0.6], [-0.45, -0.7], [-0.52, -0.61]], dtype=torch.float64)
    d = Demonstrations.from_tensordict(lqr_rollout(theta, start="uniform")[0])
    th0, dist, info = phase1(policy_model(0, 2), d, "some_irl_mle", 0.0)
    torch.testing.assert_close(th0, d.action.mean(-2), rtol=0, atol=1e-12)
    assert dist is None and info == {"singular": 0}
    th1, _, _ = phase1(policy_model(1, 2), d, "some_irl_mle", 0.0)
    W = torch.zeros(3, 3, 2, dtype=torch.float64)
    W[:, 1, 0], W[:, 2, 1] = theta[:, 0], theta[:, 1]
    torch.testing.assert_close(th1, W.reshape(3, 6), rtol=0, atol=1e-10)
    assert policy_model("diagonal", 3).n_params == 3 and policy_model(3, 2).n_params == 20
    assert variant_name(2, "some_irl_map", 0.99) == "poly2_map_pca0.99" and variant_name("diagonal", "some_irl_mle",
                                                                                          None) == "diagonal_mle_none"


def test_degree_one_with_pca_recovers_omega_as_the_true_model_does(tmp_path):
    """Noiseless experts: the degree-1 MLE equals the diagonal gains embedded in 6 parameters (the
    rest exactly 0), so whitened PCA to 2 components gives the same coordinates up to round-off and
    SOME-IRL the same omega (Property 2): every statistic of the error agrees to 1e-10, on 2 counts x 3
    data sets.  Degree 0 cannot represent the experts and is far off."""
    s = run_train([*TINY, "irl.expert_std=0", "irl.policies=[diagonal,0,1]", "irl.pca=[2]"], tmp_path)
    v = s["results"]["problems"]["2d"]["variants"]
    for n in ("12", "40"):
        a, b = v["diagonal_mle_pca2"]["error"][n], v["poly1_mle_pca2"]["error"][n]
        assert a["n"] == b["n"] == 3
        for k in ("mean", "median", "q25", "q75", "std"):
            assert abs(a[k] - b[k]) < 1e-10, (n, k, a, b)
        assert v["poly1_mle_pca2"]["pca_kept"][n] == 2
    assert v["poly0_mle_pca2"]["mean_error"][-1] > 3 * v["poly1_mle_pca2"]["mean_error"][-1]
    assert (tmp_path / "irl_unknown_policy_mle_pca2.png").is_file()


def test_map_against_mle_reports_the_shrinkage(tmp_path):
    """Both phase-1 fits on the same data: MAP moves theta_i from its MLE by a small fraction of the
    spread when every trajectory determines its gains well (the thesis's settings)."""
    s = run_train(["+exp=irl_lqr_map_vs_mle", "irl.dims=[2]", "irl.counts=[12]", "irl.repetitions=2",
                   "irl.policies=[diagonal]"], tmp_path)
    v = s["results"]["problems"]["2d"]["variants"]
    assert set(v) == {"diagonal_mle_none", "diagonal_map_none"}
    assert 0 < v["diagonal_map_none"]["map_shift"]["12"] < 0.01
    assert v["diagonal_map_none"]["map_converged"]["12"] and "map_iterations" not in v["diagonal_mle_none"]
    assert (tmp_path / "irl_unknown_policy_mle_vs_map.png").is_file()


@pytest.mark.parametrize("override,key", [
    ("irl.policies=[7]", "irl.policies"), ("irl.pca=[1.5]", "irl.pca"), ("irl.singular=lstsq", "irl.singular"),
    ("irl.methods=[some_irl_map]", "irl.expert_std"), ("irl.map_prior.dof=3", "irl.map_prior.dof"),
])
def test_bad_values_are_named_and_nothing_is_written(override, key, tmp_path):
    extra = ["irl.expert_std=0"] if key == "irl.expert_std" else []
    with pytest.raises(ValueError, match=rf"config key `{key}`.* expected"):
        run_train([*TINY, override, *extra], tmp_path)
    assert not any(tmp_path.iterdir())
