"""The LQR experiment (§5.6.1): its reward features reproduce the environment's reward, and the
thesis's protocol (20 repetitions per N in {10, ..., 1000}, 2-D and 3-D) meets its expectations."""
import pytest
import torch

from envs.lqr import LQREnv, lqr_irl_matrices
from irl import DemonstrationError, Demonstrations, feature_returns
from irl.experiments.lqr import LQRFeatures
from irl_helpers import lqr_rollout, run_train


@pytest.mark.parametrize("dim,omega", [(2, [0.3, 0.7]), (3, [0.2, 0.7, 0.1])])
def test_lqr_features_give_the_env_reward(dim, omega):
    """sum_t gamma^t r_t of an env with Q(omega), R(omega) equals Phi' omega."""
    from tensordict.nn import TensorDictModule

    Q, R = lqr_irl_matrices(dim, omega)
    env = LQREnv([1, 4], dim=dim, Q=Q, R=R, dtype=torch.float64, seed=0, start="uniform")
    theta = torch.linspace(-0.8, -0.3, 4 * dim, dtype=torch.float64).reshape(4, dim)
    pol = TensorDictModule(lambda x: theta * x, in_keys=["observation"], out_keys=["action"])
    td = env.rollout(50, policy=pol)
    d = Demonstrations(td["observation"][0], td["action"][0], td["next", "observation"][0])
    J = (td["next", "reward"][0, ..., 0] * 0.9 ** torch.arange(50, dtype=torch.float64)).sum(-1)
    torch.testing.assert_close(feature_returns(d, LQRFeatures(dim), 0.9) @ torch.tensor(omega, dtype=torch.float64), J,
                               rtol=1e-12, atol=1e-9)
    x, u = td["observation"][0], td["action"][0]
    torch.testing.assert_close(LQRFeatures(dim)(x, u, x), env.reward_features(x, u))
    xg = x.clone().requires_grad_()                                    # the torch path (autograd) agrees
    torch.testing.assert_close(LQRFeatures(dim)(xg, u, x).detach(), env.reward_features(x, u))


def test_lqr_features_of_another_size_are_named():
    d = Demonstrations.from_tensordict(lqr_rollout(torch.full((2, 2), -0.5, dtype=torch.float64), T=3))
    with pytest.raises(DemonstrationError, match=r"LQRFeatures do not fit .*expected states and actions of size 3"):
        feature_returns(d, LQRFeatures(3), 0.9)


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


@pytest.mark.parametrize("dim", [2, 3])
def test_the_features_basis_is_the_envs(dim):
    """LQRFeatures builds the IRL basis on torch alone (no envs / TorchRL import); it is the env's."""
    from irl.experiments.lqr import lqr_basis

    for mine, env in zip(lqr_basis(dim), lqr_irl_matrices(dim)):
        assert torch.equal(mine, env)


@pytest.mark.parametrize("start,std", [("fixed", 0.0), ("uniform", 0.3)])
def test_tensor_rollout_equals_the_env_step_path(start, std):
    """common.rollout steps all [R, N] experts on plain tensors (the env's own dynamics); on the same
    seeds it gives the states, actions and streamed feature returns of env.step + step_mdp to 1e-12 (the
    start states and the action noise are the same draws)."""
    from irl.experiments.common import rollout

    theta = torch.linspace(-0.9, -0.2, 3 * 4 * 2, dtype=torch.float64).reshape(3, 4, 2)
    out = []
    for via_env in (False, True):
        g = torch.Generator().manual_seed(5)
        env = LQREnv([3, 4], dim=2, dtype=torch.float64, seed=11, start=start)
        act = lambda x, t: theta * x + std * torch.randn(x.shape, generator=g, dtype=torch.float64)  # noqa: E731
        seen = []
        d, Phi = rollout(env, act, 50, LQRFeatures(2), 0.9, keep=True, via_env=via_env,
                         on_step=lambda t, x, u, x2, phi: seen.append(phi))
        out.append((d, Phi, torch.stack(seen)))
    (a, Pa, sa), (b, Pb, sb) = out
    for k in ("observation", "action", "next_observation"):
        torch.testing.assert_close(getattr(a, k), getattr(b, k), rtol=0, atol=1e-12)
    torch.testing.assert_close(Pa, Pb, rtol=0, atol=1e-12)
    torch.testing.assert_close(sa, sb, rtol=0, atol=1e-12)
    # and the dynamics are x' = A x + B u (A = B = I): an independent check of the stored steps
    torch.testing.assert_close(a.next_observation, a.observation + a.action, rtol=0, atol=1e-12)


def test_omega_overrides_compose(tmp_path):
    """irl.omega: a list when one dimension runs, +irl.omega.dim<d> per dimension (the others keep the
    thesis's), and a list with two dimensions is a one-line error naming irl.omega; the list reaches the
    experiment (its omega_true and the Riccati gains of that omega)."""
    from irl.experiments.config import lqr_omega
    from irl.experiments.lqr import expert_gains
    from irl_helpers import compose
    from omegaconf import OmegaConf

    def omega(*ov):
        return lqr_omega(OmegaConf.to_container(compose(["+exp=irl_lqr", *ov]).irl, resolve=True))

    assert omega() == {2: [0.3, 0.7], 3: [0.2, 0.7, 0.1]}
    assert omega("irl.dims=[2]", "irl.omega=[0.4,0.6]") == {2: [0.4, 0.6]}
    assert omega("+irl.omega.dim2=[0.4,0.6]") == {2: [0.4, 0.6], 3: [0.2, 0.7, 0.1]}
    assert omega("irl.omega={dim3:[0.5,0.3,0.2]}") == {2: [0.3, 0.7], 3: [0.5, 0.3, 0.2]}
    with pytest.raises(ValueError, match=r"^config key `irl.omega` = \[0.4, 0.6\] is not allowed with irl.dims = "
                                         r"\[2, 3\]: expected a list only when one dimension runs"):
        omega("irl.omega=[0.4,0.6]")
    with pytest.raises(ValueError, match=r"config key `irl.omega` = \[0.4, 0.5\] is not allowed: expected 2 "):
        omega("irl.dims=[2]", "irl.omega=[0.4,0.5]")
    with pytest.raises(ValueError, match=r"config key `irl.omega.dim3` = \[0.5, 0.5\] is not allowed: expected 3 "):
        omega("+irl.omega.dim3=[0.5,0.5]")
    s = run_train(["+exp=irl_lqr", "irl.dims=[2]", "irl.omega=[0.6,0.4]", "irl.counts=[10]", "irl.repetitions=1",
                   "irl.methods=[some_irl]"], tmp_path)
    p = s["results"]["problems"]["2d"]
    assert p["omega_true"] == [0.6, 0.4]
    torch.testing.assert_close(torch.tensor(p["expert_gains"], dtype=torch.float64), expert_gains(2, [0.6, 0.4], 0.9))
