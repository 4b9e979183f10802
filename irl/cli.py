"""Recover reward weights from your own demonstrations.

    python -m irl.cli --data outputs/<name>/<run>/transitions --features conf/irl/features/nls_rbf.yaml \\
        [--gamma 0.95] [--method some_irl_hessian] [--phase1 map] [--pca 0.99] [--out DIR]

``--data`` is a replay-buffer folder as ``train.py`` saves it (``transitions/``) or a Minari dataset
folder (auto-detected), ``--minari ID`` a local Minari dataset (``--minari-root`` or
``MINARI_DATASETS_PATH``; :mod:`hcgl_torchrl.io.minari`), ``--block C_L`` one control block's
induced episodes of the transitions (:mod:`hcgl_torchrl.io.blocks`); ``--gamma``, the
discount of the feature returns, defaults to the ``gamma`` of the run's ``summary.json`` beside it
(written by ``train.py`` and by ``irl.experiments.generate``); ``--features`` a
YAML file that Hydra instantiates into a reward-feature module (``irl.StateFeatures`` around any
``hcgl_torchrl.features`` module, ``irl.experiments.lqr.LQRFeatures``, or your own ``phi(x, u, x')`` module).  The
experts' policy model is linear-Gaussian, ``u = W' f(x)`` (``--policy linear``, ``f`` = identity or
``--policy-features``) or diagonal gains (``--policy diagonal``).

Pipeline: load and validate; phase 1 (per-trajectory MLE or MAP, then the Gaussian of the
parameters, optionally PCA), or the experts' distribution given (``--known-distribution FILE``, thesis
§5.4: SOME-IRL with ``p(theta | rho)`` known); phase 2 (``--method``).  GIRL treats all trajectories as
one expert: the pooled MLE of the policy, or its exact parameters (``--expert-gain FILE``), with
``--action-std`` or the residual std.  Prints the weights and
the diagnostics (gradient norm, Hessian eigenvalues, curvature) and writes ``reward.json`` to
``--out``; nothing is written if anything fails.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from typing import TYPE_CHECKING

from .cli_inputs import expert_gain, known_distribution
from .errors import DemonstrationError, IRLSolverError

if TYPE_CHECKING:                 # annotations only: the imports stay where the work needs them
    from .data import Demonstrations

__all__ = ["main", "recover"]

METHODS = ("some_irl", "some_irl_hessian", "some_irl_curvature", "em_irl", "girl")


def _key(s: str):
    parts = tuple(s.split("."))
    return parts if len(parts) > 1 else parts[0]


def _load_module(path: str, what: str):
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    p = Path(path)
    if not p.is_file():
        raise DemonstrationError(f"--{what}: no file {p}; give a YAML file with a _target_ (see conf/irl/features/)")
    try:
        return instantiate(OmegaConf.load(p))
    except Exception as err:  # noqa: BLE001 - Hydra wraps every failure; keep its message
        raise DemonstrationError(f"--{what} {p}: could not build the module ({err})") from err


def _action_std(model, demos, theta, given):
    if given is not None:
        return float(given)
    res = demos.action - model.mean(demos.observation, theta.unsqueeze(-2))
    std = float((res[demos.mask] ** 2).mean().sqrt())
    return max(std, 1e-6)


def _demonstrations(args, keys) -> Demonstrations:
    """``--data`` (a ``transitions/`` folder, or a Minari dataset folder: one holding
    ``data/metadata.json``) or ``--minari ID``; ``--block`` selects a block's induced episodes."""
    from .data import Demonstrations

    if (args.data is None) == (args.minari is None):
        raise DemonstrationError("give the demonstrations with exactly one of --data FOLDER and --minari DATASET_ID")
    path = None if args.data is None else Path(args.data)
    if path is not None and (path / "data" / "metadata.json").is_file():   # a Minari dataset's folder
        args.minari_root, args.minari, args.data = str(path.parent), path.name, None
        for parent in path.parents:     # its id is the path below the datasets root (namespace/name-vN)
            if (parent / "namespace_metadata.json").is_file():
                args.minari_root, args.minari = str(parent.parent), path.relative_to(parent.parent).as_posix()
    if args.minari is not None:
        if args.block is not None:
            raise DemonstrationError(f"--block {args.block} selects from a transitions/ folder; a Minari dataset holds "
                                     f"episodes already (export them with --block: python -m "
                                     f"hcgl_torchrl.io.minari export RUN_DIR --block {args.block} ...)")
        return Demonstrations.from_minari(args.minari, args.minari_root, args.expert_field)
    default = keys == {"observation": "observation", "action": "action", "next_observation": ("next", "observation")}
    return Demonstrations.from_buffer(args.data, None if default else keys, block=args.block)


def _gamma(args, demos=None) -> float:
    """``--gamma``, or the ``gamma`` of ``summary.json`` in the run folder above ``--data`` (or
    the dataset's ``hcgl_gamma`` metadata for a Minari dataset exported from a run)."""
    gamma, where = args.gamma, "--gamma"
    if gamma is None and args.data is None:
        gamma = (demos.extra.get("metadata") or {}).get("hcgl_gamma") if demos is not None else None
        where = f"Minari dataset {args.minari} (metadata hcgl_gamma)"
        if gamma is None:
            raise DemonstrationError(f"give --gamma (the discount of the feature returns): {where} is not set "
                                     f"(datasets exported by hcgl_torchrl.io.minari carry it)")
    if gamma is None:
        summary = Path(args.data).parent / "summary.json"
        where = str(summary)
        try:
            gamma = json.loads(summary.read_text()).get("gamma")
        except (OSError, ValueError, AttributeError):
            gamma = None
        if gamma is None:
            raise DemonstrationError(f"give --gamma (the discount of the feature returns): {summary} does not hold "
                                     f"the run's gamma (train.py and irl.experiments.generate write it)")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0.0 < float(gamma) <= 1.0:
        raise DemonstrationError(f"{where}: gamma must be a number in (0, 1], got {gamma!r}")
    return float(gamma)


def _policy_hint(args, model, theta) -> str:
    """What to change when the experts' parameters do not spread over every dimension: the
    parameters that never vary and, when they are exactly the off-diagonal gains of ``--policy
    linear`` on raw states, the model that fits (``--policy diagonal``)."""
    spread = theta.std(0)
    fixed = (spread <= 1e-6 * spread.max().clamp_min(1e-300)).nonzero().flatten().tolist()
    if not fixed:
        return "; with the CLI: --pca K keeps K principal components (a number < 1: that share of the variance)"
    hint = f"; the parameters {fixed} of --policy {args.policy} (theta = vec(W), W [features, actions]) never vary"
    U = model.action_dim
    if args.policy == "linear" and args.policy_features is None and model.n_features == U:
        off = sorted(set(range(model.n_params)) - {f * U + f for f in range(U)})
        if fixed == off:
            return f"{hint}: they are the off-diagonal gains (each action reads only its own state), use --policy diagonal"
    return f"{hint}: drop them with --pca K (K = the parameters that vary) or fewer --policy-features"


def recover(args) -> dict:
    """Everything except writing: returns the report dict (raises on bad input)."""
    import torch

    from .data import Demonstrations
    from .features import feature_returns
    from .models import DiagonalGainModel, LinearFeatureModel
    from .phase1 import PCA, NormalWishartPrior, fit_gaussian, map_params, mle_params
    from .phase2 import solve_girl
    from .phase2.girl import girl_terms

    _check_flags(args)
    keys = {"observation": _key(args.obs_key), "action": _key(args.action_key),
            "next_observation": _key(args.next_obs_key)}
    demos = _demonstrations(args, keys)
    features = _load_module(args.features, "features")
    args.gamma = _gamma(args, demos)
    Phi = feature_returns(demos, features, args.gamma)
    if args.policy == "diagonal":
        if demos.obs_dim != demos.action_dim:
            raise DemonstrationError(f"--policy diagonal needs states and actions of the same size, got "
                                     f"{demos.obs_dim} and {demos.action_dim}; use --policy linear")
        model = DiagonalGainModel(demos.obs_dim)
    else:
        pf = _load_module(args.policy_features, "policy-features") if args.policy_features else None
        model = LinearFeatureModel(demos.action_dim, in_dim=demos.obs_dim, features=pf)
    model.check(demos)
    n_experts = int(torch.unique(demos.extra["expert"]).numel()) if "expert" in demos.extra else None
    report = {"data": str(args.data if args.data is not None else f"minari:{args.minari}"),
              "block": args.block, "n_experts": n_experts, "n_trajectories": demos.n_trajectories,
              "n_dropped_episodes": demos.n_dropped,
              "horizon": demos.horizon, "n_features": int(Phi.shape[-1]), "n_policy_params": model.n_params,
              "method": args.method, "gamma": args.gamma}
    if args.method == "girl":
        # one expert: the pooled maximum-likelihood policy of all trajectories
        pooled = Demonstrations(demos.observation.reshape(1, -1, demos.obs_dim),
                                demos.action.reshape(1, -1, demos.action_dim),
                                demos.next_observation.reshape(1, -1, demos.obs_dim), demos.mask.reshape(1, -1),
                                source=demos.source)
        theta = mle_params(model, pooled)[0] if args.expert_gain is None else expert_gain(args.expert_gain, model)
        std = _action_std(model, demos, theta, args.action_std)
        M, Phi = girl_terms(model, demos, theta, std, features, args.gamma)
        est = solve_girl(M, Phi, args.constant_tol, args.unseen_tol)
        report["phase1"] = {"policy_params": theta.tolist(), "action_std": std,
                            "source": "pooled MLE" if args.expert_gain is None else str(args.expert_gain)}
    elif args.known_distribution is not None:
        known = known_distribution(args.known_distribution, model, demos)
        theta = known["theta"] if "theta" in known else mle_params(model, demos)
        mean, cov = known["mean"], known["cov"]
        report["phase1"] = {"phase1": "known distribution", "source": str(args.known_distribution),
                            "theta": "given" if "theta" in known else "per-trajectory MLE"}
        est = _phase2(args, theta, Phi, mean, cov)
    else:
        std = args.action_std if args.action_std is not None else 1.0
        if (args.phase1 or "mle") == "map":
            if args.action_std is None:
                th0 = mle_params(model, demos)
                std = _action_std(model, demos, th0, None)
            res = map_params(model, demos, std, NormalWishartPrior(args.prior_mean, args.prior_kappa, None,
                                                                   args.prior_cov))
            theta = res.theta
        else:
            theta = mle_params(model, demos, std)
        info = {"phase1": args.phase1 or "mle", "policy_params_mean": theta.mean(0).tolist()}
        if args.pca is not None:
            pca = PCA(int(args.pca) if args.pca >= 1 else float(args.pca))
            z = pca.fit_transform(theta)
            if z.shape[0] <= z.shape[1]:
                raise DemonstrationError(f"{z.shape[0]} trajectories for {z.shape[1]} PCA components: keep fewer "
                                         f"components (--pca) or record more trajectories")
            mean, cov = pca.distribution()
            theta = z
            info.update(pca_components=pca.n_kept, pca_explained=pca.explained)
        else:
            try:
                mean, cov = fit_gaussian(theta)
            except DemonstrationError as err:
                raise DemonstrationError(f"{err}{_policy_hint(args, model, theta)}") from None
        est = _phase2(args, theta, Phi, mean, cov)
        report["phase1"] = info
    report["reward"] = est.as_dict()
    return report


def _phase2(args, theta, Phi, mean, cov):
    """SOME-IRL (``--method``) or EM-IRL on the parameters ``theta [N, P]`` of the experts' distribution
    ``N(mean, cov)``: :func:`irl.phase2.some_irl_terms` then :func:`irl.phase2.solve_some_irl`, the calls of
    :mod:`irl.experiments.lqr`'s known-distribution SOME-IRL."""
    from .phase2 import em_irl, solve_some_irl, some_irl_terms

    M, H = some_irl_terms(theta, Phi, mean, cov, args.baseline, hessian=True)
    if args.method == "em_irl":
        est = em_irl(theta, Phi, mean, cov, args.beta, args.constant_tol, args.unseen_tol)
        from .phase2.result import diagnostics

        d = diagnostics(M[:, est.active.mask], H[est.active.mask], est.omega[est.active.mask].numpy())
        est.hessian_eigenvalues, est.curvature = d["hessian_eigenvalues"], d["curvature"]
        return est
    con = {"some_irl": "none", "some_irl_hessian": "hessian", "some_irl_curvature": "curvature"}[args.method]
    return solve_some_irl(M, H, Phi, con, args.eps, args.constant_tol, args.unseen_tol)


def _check_flags(args) -> None:
    """Flags that contradict each other: a known distribution skips phase 1 (no --phase1 / --pca) and
    feeds SOME-IRL or EM-IRL; a known gain is GIRL's."""
    if args.known_distribution is not None and args.expert_gain is not None:
        raise DemonstrationError("--known-distribution (SOME-IRL / EM-IRL) and --expert-gain (GIRL) exclude each "
                                 "other: give one")
    if args.known_distribution is not None:
        if args.method == "girl":
            raise DemonstrationError("--known-distribution feeds SOME-IRL or EM-IRL, not --method girl: GIRL takes "
                                     "its expert's parameters from --expert-gain FILE")
        given = [f for f, v in (("--phase1", args.phase1), ("--pca", args.pca)) if v is not None]
        if given:
            raise DemonstrationError(f"--known-distribution skips phase 1 (the experts' distribution is given): "
                                     f"drop {' and '.join(given)}")
    if args.expert_gain is not None and args.method != "girl":
        raise DemonstrationError(f"--expert-gain gives GIRL's expert policy: add --method girl (got --method "
                                 f"{args.method}), or give SOME-IRL the experts' distribution with "
                                 f"--known-distribution FILE")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m irl.cli", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=None, help="replay-buffer folder (the transitions/ of a train.py run) or a "
                                                "Minari dataset folder")
    p.add_argument("--minari", default=None, metavar="DATASET_ID", help="a local Minari dataset, e.g. hcgl/lqr-v0")
    p.add_argument("--minari-root", default=None, help="Minari datasets folder (default: MINARI_DATASETS_PATH or "
                                                       "~/.minari/datasets)")
    p.add_argument("--expert-field", default="expert_id",
                   help="Minari episode-metadata field naming each episode's expert (default expert_id)")
    p.add_argument("--block", default=None, help="a control block's induced episodes (e.g. C_L) instead of the env's")
    p.add_argument("--features", required=True, help="YAML of the reward-feature module (Hydra _target_)")
    p.add_argument("--gamma", type=float, default=None,
                   help="discount of the feature returns (default: the gamma of <data>/../summary.json)")
    p.add_argument("--method", choices=METHODS, default="some_irl")
    p.add_argument("--phase1", choices=("mle", "map"), default=None, help="per-trajectory fit (default: mle)")
    p.add_argument("--policy", choices=("linear", "diagonal"), default="linear")
    p.add_argument("--policy-features", default=None, help="YAML of the policy's state features (default: x)")
    p.add_argument("--action-std", type=float, default=None, help="experts' action std (default: residual std)")
    p.add_argument("--pca", type=float, default=None, help="PCA components (int) or variance fraction (< 1)")
    p.add_argument("--known-distribution", default=None, metavar="FILE",
                   help="SOME-IRL / EM-IRL with the experts' parameter distribution given (phase 1 skipped): .json "
                        "or .npz with mean [P], cov [P, P] and optionally theta [N, P] (else the per-trajectory MLE)")
    p.add_argument("--expert-gain", default=None, metavar="FILE",
                   help="--method girl with the expert's exact policy parameters: .json or .npz with theta [P]")
    p.add_argument("--eps", type=float, default=None, help="Hessian / curvature threshold (orig 0.05 / 0.025)")
    p.add_argument("--baseline", choices=("optimal", "component", "none"), default="optimal")
    p.add_argument("--beta", type=float, default=1.0, help="EM-IRL temperature")
    p.add_argument("--prior-mean", type=float, default=0.0)
    p.add_argument("--prior-kappa", type=float, default=1e-3)
    p.add_argument("--prior-cov", type=float, default=1e-3)
    p.add_argument("--constant-tol", type=float, default=1e-4)
    p.add_argument("--unseen-tol", type=float, default=1e-6)
    p.add_argument("--obs-key", default="observation", help="dot-separated key, e.g. hcgl.C_L.in")
    p.add_argument("--action-key", default="action")
    p.add_argument("--next-obs-key", default="next.observation")
    p.add_argument("--out", default=None, help="output folder (default: outputs/irl/<time>)")
    return p


def _print(report: dict) -> None:
    r = report["reward"]
    print(f"{report['method']} on {report['n_trajectories']} trajectories ({report['n_dropped_episodes']} incomplete "
          f"dropped), {report['n_features']} reward features, {report['n_policy_params']} policy parameters")
    if report.get("block") or str(report["data"]).startswith("minari:"):
        block = f", block {report['block']}'s induced episodes" if report.get("block") else ""
        experts = f", {report['n_experts']} experts" if report.get("n_experts") is not None else ""
        print(f"data: {report['data']}{block}{experts}")
    w = r["omega"]
    order = sorted(range(len(w)), key=lambda i: -w[i])
    print("reward weights (largest first): " + ", ".join(f"phi[{i}] {w[i]:.4f}" for i in order if w[i] > 1e-6))
    if r["dropped_constant"] or r["dropped_unseen"]:
        print(f"dropped features: constant {r['dropped_constant']}, never reached {r['dropped_unseen']}")
    print(f"gradient norm ||G omega|| = {r['grad_norm']:.4g}")
    if r["hessian_eigenvalues"] is not None:
        print("Hessian eigenvalues: " + ", ".join(f"{v:.4g}" for v in r["hessian_eigenvalues"])
              + f"; curvature g'Hg = {r['curvature']:.4g}")


def quiet_torchrl() -> None:
    """TorchRL logs an INFO line per storage it builds; a command-line tool prints only its own
    lines (a user's ``RL_LOGGING_LEVEL`` still wins).  TorchRL sets its logger's level when it is
    imported, from ``RL_LOGGING_LEVEL``: if it is imported already, raise the level now, else set the
    variable for its import, so that a run that never needs TorchRL (``irl.cli`` on a ``transitions/``
    folder) does not import it just to silence it."""
    import logging
    import os

    if "RL_LOGGING_LEVEL" in os.environ:
        return
    if "torchrl" in sys.modules:
        logging.getLogger("torchrl").setLevel(logging.WARNING)
    else:
        os.environ["RL_LOGGING_LEVEL"] = "WARNING"


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    import torch

    torch.set_num_threads(1)
    quiet_torchrl()
    try:
        report = recover(args)
    except (DemonstrationError, IRLSolverError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("outputs") / "irl" / time.strftime("%Y-%m-%d_%H-%M-%S")
    from hcgl_torchrl.io.files import atomic_write_text

    atomic_write_text(out / "reward.json", json.dumps(report, indent=2) + "\n")
    _print(report)
    print(f"saved {out / 'reward.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
