"""python -m irl.cli on a replay-buffer folder: weights and diagnostics printed and saved; every bad
input is a one-line error (exit status 2) and nothing is written."""
import json
from pathlib import Path

import pytest
import torch

from irl import cli
from irl.experiments.generate import expert_rollouts
from irl_helpers import save_buffer

ROOT = Path(__file__).resolve().parents[2]
LQR2 = str(ROOT / "conf" / "irl" / "features" / "lqr2.yaml")
NLS = str(ROOT / "conf" / "irl" / "features" / "nls_rbf.yaml")


@pytest.fixture(scope="module")
def lqr_buffer(tmp_path_factory):
    td, _ = expert_rollouts("lqr", 150, seed=0, dim=2)
    return save_buffer(td, tmp_path_factory.mktemp("lqr"))


def _args(data, out, *extra, features=LQR2):
    return ["--data", str(data), "--features", features, "--gamma", "0.9", "--policy", "diagonal",
            "--out", str(out), *extra]


@pytest.mark.parametrize("method", ["some_irl", "some_irl_hessian", "em_irl"])
def test_recovers_the_lqr_weights(method, lqr_buffer, tmp_path, capsys):
    assert cli.main(_args(lqr_buffer, tmp_path / "out", "--method", method)) == 0
    rep = json.loads((tmp_path / "out" / "reward.json").read_text())
    assert rep["n_trajectories"] == 150 and rep["n_policy_params"] == 2
    omega = torch.tensor(rep["reward"]["omega"])
    assert float((omega - torch.tensor([0.3, 0.7])).norm()) < 0.05
    assert len(rep["reward"]["hessian_eigenvalues"]) == 2 and rep["reward"]["grad_norm"] >= 0
    printed = capsys.readouterr().out
    assert "reward weights" in printed and "gradient norm" in printed and "Hessian eigenvalues" in printed


def test_map_pca_and_girl_paths(lqr_buffer, tmp_path):
    assert cli.main(_args(lqr_buffer, tmp_path / "a", "--phase1", "map", "--action-std", "0.01", "--pca", "2")) == 0
    assert json.loads((tmp_path / "a" / "reward.json").read_text())["phase1"]["pca_components"] == 2
    td, _ = expert_rollouts("lqr", 80, seed=1, dim=2, action_std=0.05)
    buf = save_buffer(td, tmp_path / "noisy")
    assert cli.main(_args(buf, tmp_path / "g", "--method", "girl", "--action-std", "0.05")) == 0
    assert json.loads((tmp_path / "g" / "reward.json").read_text())["reward"]["method"] == "girl"


def _fails(args, capsys, needle, out):
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err, err
    assert not Path(out).exists()


def test_bad_inputs(tmp_path, capsys):
    td, _ = expert_rollouts("lqr", 20, seed=2, dim=2)
    out = tmp_path / "out"
    # a buffer without the action key
    _fails(_args(save_buffer(td.exclude("action"), tmp_path / "noact"), out), capsys, "missing key(s) ['action']", out)
    # NaN in the data
    bad = td.clone()
    bad["next", "observation"][0, 3, 7, 1] = float("nan")
    _fails(_args(save_buffer(bad, tmp_path / "nan"), out), capsys, "next observation is NaN or infinite at trajectory 3",
           out)
    good = save_buffer(td, tmp_path / "good")
    # features of the wrong dimension
    f3 = tmp_path / "lqr3.yaml"
    f3.write_text("_target_: irl.experiments.lqr.LQRFeatures\ndim: 3\n")
    _fails(_args(good, out, features=str(f3)), capsys, "do not fit the demonstrations", out)
    # fewer trajectories than policy parameters
    few = save_buffer(expert_rollouts("lqr", 2, seed=3, dim=2)[0], tmp_path / "few")
    _fails(_args(few, out), capsys, "2 trajectories for 2 policy parameters", out)
    # not a buffer, not a feature file
    _fails(_args(tmp_path, out), capsys, "is not a saved replay buffer", out)
    _fails(_args(good, out, features=str(tmp_path / "none.yaml")), capsys, "no file", out)
    # an infeasible Hessian threshold
    _fails(_args(good, out, "--method", "some_irl_hessian", "--eps", "1e9"), capsys, "Hessian constraint", out)



def test_a_truncated_action_file_is_one_line_error_and_nothing_written(tmp_path, capsys):
    data = save_buffer(expert_rollouts("lqr", 20, seed=0, dim=2)[0], tmp_path / "run")
    f = data / "storage" / "action.memmap"
    full = f.stat().st_size
    f.write_bytes(f.read_bytes()[: full * 5 // 8])
    out = tmp_path / "out"
    assert cli.main(_args(data, out)) == 2
    err = capsys.readouterr().err
    assert f"action.memmap: {full * 5 // 8} bytes, expected {full}" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and f.stat().st_size == full * 5 // 8

def test_nls_features_on_nls_data(tmp_path):
    td, _ = expert_rollouts("nls", 100, seed=0)
    buf = save_buffer(td, tmp_path / "nls")
    args = ["--data", str(buf), "--features", NLS, "--gamma", "0.95", "--method", "some_irl_curvature",
            "--out", str(tmp_path / "o")]
    assert cli.main(args) == 0
    rep = json.loads((tmp_path / "o" / "reward.json").read_text())["reward"]
    assert len(rep["omega"]) == 25 and rep["curvature"] <= -0.025 * (1 - 1e-6) and rep["dropped_constant"]


def test_deterministic_diagonal_experts_under_the_linear_model_name_the_diagonal_model(lqr_buffer, tmp_path, capsys):
    """The LQR experts' gains are diagonal (u_k = theta_k x_k), so under --policy linear the fitted
    off-diagonal entries of W (theta indices 1 and 2 of vec(W), W [2, 2]) are 0 for every expert and
    the experts' covariance is singular: the error names those parameters and --policy diagonal."""
    args = [a for a in _args(lqr_buffer, tmp_path / "out") if a != "diagonal"]
    args[args.index("--policy") + 1:args.index("--policy") + 1] = ["linear"]
    _fails(args, capsys, "the parameters [1, 2] of --policy linear", tmp_path / "out")
    assert cli.main(args) == 2 and "use --policy diagonal" in capsys.readouterr().err


def test_gamma_comes_from_the_run_summary_when_not_given(tmp_path, capsys):
    """irl.experiments.generate writes summary.json with the LQR env's gamma (0.9, envs/lqr.py); the
    CLI without --gamma uses it and recovers the weights the experts were built for (0.3, 0.7); with
    no summary.json (or a gamma outside (0, 1]) it asks for --gamma and writes nothing."""
    from irl.experiments import generate

    assert generate.main(["lqr", "--n", "120", "--out", str(tmp_path / "run")]) == 0
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["gamma"] == 0.9
    args = [a for a in _args(tmp_path / "run" / "transitions", tmp_path / "out") if a not in ("--gamma", "0.9")]
    assert cli.main(args) == 0
    rep = json.loads((tmp_path / "out" / "reward.json").read_text())
    assert rep["gamma"] == 0.9
    assert float((torch.tensor(rep["reward"]["omega"]) - torch.tensor([0.3, 0.7])).norm()) < 0.05
    capsys.readouterr()
    (tmp_path / "run" / "summary.json").write_text('{"gamma": 1.5}')
    _fails(args[:-1] + [str(tmp_path / "bad")], capsys, "gamma must be a number in (0, 1], got 1.5", tmp_path / "bad")
    (tmp_path / "run" / "summary.json").unlink()
    _fails(args[:-1] + [str(tmp_path / "none")], capsys, "give --gamma", tmp_path / "none")


def test_the_cli_silences_torchrls_info_lines_unless_the_user_sets_their_level(monkeypatch):
    """TorchRL logs one INFO line per storage; the CLI raises the 'torchrl' logger to WARNING, and
    leaves it alone when RL_LOGGING_LEVEL is set."""
    import logging

    log = logging.getLogger("torchrl")
    before = log.level
    try:
        monkeypatch.setenv("RL_LOGGING_LEVEL", "INFO")
        log.setLevel(logging.INFO)
        cli.quiet_torchrl()
        assert log.isEnabledFor(logging.INFO)                      # the user asked for INFO: kept
        monkeypatch.delenv("RL_LOGGING_LEVEL")
        cli.quiet_torchrl()
        assert not log.isEnabledFor(logging.INFO) and log.isEnabledFor(logging.WARNING)
    finally:
        log.setLevel(before)


def test_generated_experts_follow_the_omega_given_on_the_command_line(tmp_path, capsys):
    """``generate lqr --omega 0.6 0.4``: experts built for omega* = (0.6, 0.4) (the Riccati gains of
    that reward); SOME-IRL recovers it. An omega of the wrong length or off the simplex, or --omega
    for the ship, is a one-line error and writes nothing."""
    from irl.experiments import generate

    run = tmp_path / "run"
    assert generate.main(["lqr", "--n", "120", "--omega", "0.6", "0.4", "--spread", "1e-3", "--out", str(run)]) == 0
    args = [a for a in _args(run / "transitions", tmp_path / "out") if a not in ("--gamma", "0.9")]
    assert cli.main(args) == 0
    omega = torch.tensor(json.loads((tmp_path / "out" / "reward.json").read_text())["reward"]["omega"])
    assert float((omega - torch.tensor([0.6, 0.4])).norm()) < 0.05
    capsys.readouterr()
    for bad, needle in ((["lqr", "--omega", "0.5", "0.3"], "summing to 1"),
                        (["lqr", "--omega", "1.0"], "must be 2 non-negative weights"),
                        (["ship", "--omega", "0.5", "0.5"], "--omega and --spread set the lqr / nls experts")):
        assert generate.main([*bad, "--n", "5", "--out", str(tmp_path / "bad")]) == 2
        assert needle in capsys.readouterr().err
        assert not (tmp_path / "bad").exists()


def test_every_shipped_experiment_has_a_features_file():
    """conf/irl/features/ holds the reward features of each IRL experiment: the ship file gives the
    tiles of +exp=irl_ship (one active tile, the one of (x, y): tile (i, j) of the 7.5 m grid), the
    LQR files one feature per state dimension."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from irl.experiments.ship_rl import make_env, reward_features

    conf = Path(__file__).resolve().parents[2] / "conf" / "irl" / "features"
    assert {p.name for p in conf.glob("*.yaml")} >= {"lqr2.yaml", "lqr3.yaml", "nls_rbf.yaml", "ship_tiles.yaml"}
    ship = instantiate(OmegaConf.load(conf / "ship_tiles.yaml"))
    x = torch.tensor([[3.0, 3.0, 0.1, 0.0], [149.0, 0.5, -1.0, 0.2], [40.0, 100.0, 0.0, 0.0]], dtype=torch.float64)
    phi = ship(x, None, None)
    assert phi.shape == (3, 400) and torch.equal(phi.sum(-1), torch.ones(3, dtype=phi.dtype))
    assert phi[0, 0] == 1                                         # (3, 3) lies in the corner tile (0, 0)
    assert torch.equal(phi, reward_features(make_env())(x).to(phi.dtype))
    for k in (2, 3):
        assert instantiate(OmegaConf.load(conf / f"lqr{k}.yaml")).n_features == k


def test_three_dimensional_lqr_weights_recovered_from_its_features_file(tmp_path):
    """generate lqr --dim 3 builds experts for omega* = (0.2, 0.7, 0.1); the CLI with lqr3.yaml and no
    --gamma (read from summary.json) recovers it."""
    from irl.experiments import generate

    assert generate.main(["lqr", "--dim", "3", "--n", "150", "--out", str(tmp_path / "run")]) == 0
    args = ["--data", str(tmp_path / "run" / "transitions"), "--policy", "diagonal", "--out", str(tmp_path / "out"),
            "--features", str(Path(__file__).resolve().parents[2] / "conf" / "irl" / "features" / "lqr3.yaml")]
    assert cli.main(args) == 0
    omega = torch.tensor(json.loads((tmp_path / "out" / "reward.json").read_text())["reward"]["omega"])
    assert float((omega - torch.tensor([0.2, 0.7, 0.1])).norm()) < 0.05, omega


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """``generate lqr`` data (200 deterministic experts) with its experts.json / expert_gain.json."""
    from irl.experiments import generate

    run = tmp_path_factory.mktemp("gen") / "run"
    assert generate.main(["lqr", "--n", "200", "--seed", "4", "--out", str(run)]) == 0
    return run


def _library_some_irl(theta, mean, cov, n, seed):
    """SOME-IRL with the known distribution as irl/experiments/lqr.py runs it: the experts' rollouts
    streamed through LQRFeatures (irl.experiments.common.rollout), some_irl_terms, solve_some_irl."""
    from envs.lqr import LQREnv
    from irl.experiments.common import rollout
    from irl.experiments.lqr import LQRFeatures
    from irl.phase2 import solve_some_irl, some_irl_terms

    env = LQREnv([1, n], dim=2, dtype=torch.float64, seed=seed + 1)
    _, Phi = rollout(env, lambda x, t: theta * x, 50, LQRFeatures(2), 0.9, keep=False)
    M, _ = some_irl_terms(theta.unsqueeze(0), Phi, mean.unsqueeze(0), cov.unsqueeze(0), "optimal")
    return solve_some_irl(M[0], None, Phi[0]).omega


def test_known_distribution_equals_the_library_call(generated, tmp_path):
    """--known-distribution experts.json (mean, cov = spread I, each trajectory's theta, as generate wrote
    them) gives the omega of lqr.py's known-distribution SOME-IRL on the same experts to 1e-12; without
    theta in the file the per-trajectory MLE of these noiseless experts stands in for it (1e-9)."""
    known = json.loads((generated / "experts.json").read_text())
    theta, mean, cov = (torch.tensor(known[k], dtype=torch.float64) for k in ("theta", "mean", "cov"))
    assert torch.equal(cov, 1e-3 * torch.eye(2, dtype=torch.float64)) and theta.shape == (200, 2)
    want = _library_some_irl(theta, mean, cov, 200, seed=4)
    base = [a for a in _args(generated / "transitions", tmp_path / "o") if a not in ("--gamma", "0.9")]
    assert cli.main([*base, "--known-distribution", str(generated / "experts.json")]) == 0
    rep = json.loads((tmp_path / "o" / "reward.json").read_text())
    assert rep["phase1"]["theta"] == "given"
    torch.testing.assert_close(torch.tensor(rep["reward"]["omega"], dtype=torch.float64), want, rtol=0, atol=1e-12)
    assert float((want - torch.tensor([0.3, 0.7], dtype=torch.float64)).norm()) < 0.02
    import numpy as np

    np.savez(tmp_path / "no_theta.npz", mean=mean.numpy(), cov=cov.numpy())
    out = tmp_path / "o2"
    assert cli.main([*base[:-1], str(out), "--known-distribution", str(tmp_path / "no_theta.npz")]) == 0
    rep = json.loads((out / "reward.json").read_text())
    assert rep["phase1"]["theta"] == "per-trajectory MLE"
    torch.testing.assert_close(torch.tensor(rep["reward"]["omega"], dtype=torch.float64), want, rtol=0, atol=1e-9)


def test_expert_gain_is_girls_exact_policy(tmp_path):
    """generate lqr --spread 0 --action-std 0.05: every trajectory from the one Gaussian expert
    u ~ N(theta* x, 0.05^2); --method girl --expert-gain expert_gain.json (theta = theta*) equals the
    library's GIRL (girl_terms + solve_girl) with that theta to 1e-12 and lands near omega* = (0.3, 0.7)."""
    from irl import Demonstrations, DiagonalGainModel
    from irl.experiments import generate
    from irl.experiments.lqr import LQRFeatures
    from irl.phase2 import solve_girl
    from irl.phase2.girl import girl_terms

    run = tmp_path / "run"
    assert generate.main(["lqr", "--n", "300", "--spread", "0", "--action-std", "0.05", "--out", str(run)]) == 0
    gain = torch.tensor(json.loads((run / "expert_gain.json").read_text())["theta"], dtype=torch.float64)
    args = [a for a in _args(run / "transitions", tmp_path / "o") if a not in ("--gamma", "0.9")]
    assert cli.main([*args, "--method", "girl", "--expert-gain", str(run / "expert_gain.json"),
                     "--action-std", "0.05"]) == 0
    rep = json.loads((tmp_path / "o" / "reward.json").read_text())
    demos = Demonstrations.from_buffer(run / "transitions")
    M, Phi = girl_terms(DiagonalGainModel(2), demos, gain, 0.05, LQRFeatures(2), 0.9)
    want = solve_girl(M, Phi).omega
    assert rep["phase1"]["policy_params"] == gain.tolist()
    torch.testing.assert_close(torch.tensor(rep["reward"]["omega"], dtype=torch.float64), want, rtol=0, atol=1e-12)
    assert float((want - torch.tensor([0.3, 0.7], dtype=torch.float64)).norm()) < 0.1


def test_known_parameter_files_are_checked(generated, tmp_path, capsys):
    """Each bad --known-distribution / --expert-gain file or flag combination: one line naming the file,
    the shape found and the one expected; exit status 2, nothing written."""
    base = [a for a in _args(generated / "transitions", tmp_path / "o") if a not in ("--gamma", "0.9")]
    out = tmp_path / "o"

    def write(name, **arrays):
        p = tmp_path / name
        p.write_text(json.dumps(arrays))
        return str(p)

    eye = [[1e-3, 0.0], [0.0, 1e-3]]
    for f, needle in (
            (write("m3.json", mean=[-0.5, -0.7, 0.1], cov=eye), "m3.json: mean has shape [3], expected [2]"),
            (write("c23.json", mean=[-0.5, -0.7], cov=[[1, 0, 0], [0, 1, 0]]), "cov has shape [2, 3], expected [2, 2]"),
            (write("t.json", mean=[-0.5, -0.7], cov=eye, theta=[[-0.5, -0.7]] * 199),
             "theta has shape [199, 2], expected [200, 2] (200 trajectories x 2 parameters)"),
            (write("sing.json", mean=[-0.5, -0.7], cov=[[1e-3, 0.0], [0.0, 0.0]]), "not a symmetric positive-definite"),
            (write("nocov.json", mean=[-0.5, -0.7]), "missing ['cov'], it holds ['mean']"),
            (write("inf.json", mean=[-0.5, float("inf")], cov=eye), "mean holds NaN or infinite values"),
            (str(tmp_path / "none.json"), "--known-distribution: no file"),
            (write("x.txt", mean=[0.0]), "unknown format '.txt'")):
        _fails([*base, "--known-distribution", f], capsys, needle, out)
    _fails([*base, "--method", "girl", "--expert-gain", write("g.json", theta=[1.0, 2.0, 3.0])], capsys,
           "g.json: theta has shape [3], expected [2] (the 2 parameters of the policy model)", out)
    good = str(generated / "experts.json")
    _fails([*base, "--known-distribution", good, "--method", "girl"], capsys, "not --method girl", out)
    _fails([*base, "--known-distribution", good, "--pca", "2"], capsys, "skips phase 1 (the experts' distribution "
           "is given): drop --pca", out)
    _fails([*base, "--expert-gain", str(generated / "expert_gain.json")], capsys, "add --method girl", out)
    for line in capsys.readouterr().err.splitlines():
        assert line.startswith("error: ")


def test_importing_the_cli_and_recovering_lqr_weights_never_import_torchrl(lqr_buffer, tmp_path):
    """Cold start: `import irl.cli` (what --help needs) loads neither torch nor TorchRL, tensordict, cvxpy,
    scipy.stats, matplotlib or Hydra; a whole recovery from a transitions/ folder loads torch and Hydra
    (the features YAML) but still neither TorchRL nor tensordict nor matplotlib, nor cvxpy (the QP goes to
    Clarabel directly) with its scipy.stats (fresh process)."""
    import subprocess
    import sys

    heavy = ("torch", "torchrl", "tensordict", "cvxpy", "scipy.stats", "matplotlib", "hydra")
    code = ("import sys; import irl.cli as c; before = [m for m in %r if m in sys.modules]; "
            "rc = c.main(%r); print(before, rc, [m for m in %r if m in sys.modules])"
            % (heavy, _args(lqr_buffer, tmp_path / "o"), heavy))
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    line = res.stdout.strip().splitlines()[-1]
    assert line == "[] 0 ['torch', 'hydra']", line
    assert "INFO" not in res.stdout + res.stderr
