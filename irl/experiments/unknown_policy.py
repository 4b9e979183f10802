"""SOME-IRL when the experts' policy model is unknown (thesis §5.2.3 and Fig. 5.7), and MAP against
MLE phase 1 (§5.2.1-5.2.2) on the same data: ``python train.py +exp=irl_lqr_unknown_policy``.

The experts are those of the LQR experiments (:mod:`.lqr`, §5.6.1): diagonal gains
``theta_i ~ N(theta*, expert_var I)`` around the Riccati-optimal ``theta*`` of ``omega*``, acting
``u = theta_i * x + expert_std * eps``.  The learner does not know that model.  It fits each
trajectory with one of ``irl.policies``:

* an int ``n``: polynomial features of the state of degree ``<= n`` (thesis §3.11.4, constant
  included) and one weight vector per action (:class:`~irl.models.LinearFeatureModel`); degree 0
  (a constant action) cannot represent the experts, degree 1 can (with a constant and the
  off-diagonal gains that never vary across experts), degrees 2-3 are more expressive than needed;
* ``diagonal``: the experts' own model (:class:`~irl.models.DiagonalGainModel`), the reference.

Phase 1 (``irl.methods``: ``some_irl_mle`` / ``some_irl_map``) fits every trajectory with
:func:`~irl.phase1.mle_params` (``irl.singular: pinv`` takes the minimum-norm fit of trajectories whose
states do not determine every parameter) plus :func:`~irl.phase1.fit_gaussian`, or with
:func:`~irl.phase1.map_params` under ``irl.map_prior``.  Then, for each entry of ``irl.pca``, either
no projection (``null``) or :class:`~irl.phase1.PCA` (a count, or the share of the variance to keep),
and SOME-IRL phase 2 (:func:`~irl.phase2.solve_some_irl`).  Error: ``||omega - omega*||``.  Every
variant of one ``(dim, N)`` sees the same trajectories (paired comparison); a variant that cannot be
fitted on a data set (e.g. no PCA with fewer trajectories than parameters) counts as ``failed``.
"""
from __future__ import annotations

import math

import torch

from envs.lqr import LQREnv
from hcgl_torchrl.features import PolynomialBasis

from ..data import Demonstrations
from ..errors import DemonstrationError
from ..models import DiagonalGainModel, LinearFeatureModel
from ..phase1 import PCA, SINGULAR, NormalWishartPrior, fit_gaussian, map_params, mle_params, normal_equations
from ..phase1 import rank_deficient
from ..phase2 import solve_some_irl, some_irl_terms
from ..phase2.gradients import BASELINES
from .common import Timer, env_seed, generator, rollout, stats
from .config import _is_int, _is_num, _need
from .lqr import LQRFeatures, expert_gains

__all__ = ["METHODS", "policy_model", "phase1", "variant_name", "check_unknown_policy_config", "run_unknown_policy",
           "report_lines"]

METHODS = ("some_irl_mle", "some_irl_map")
_BUDGET = 1 << 26          # bytes of [reps, N, T, d_u, P] per phase-1 chunk of repetitions (bounds its tensors)


def policy_model(policy, dim: int):
    """The learner's policy model: ``"diagonal"`` or a polynomial degree ``n >= 0``."""
    if policy == "diagonal":
        return DiagonalGainModel(dim)
    if not _is_int(policy) or policy < 0:
        raise ValueError(f"policy must be 'diagonal' or a polynomial degree >= 0, got {policy!r}")
    return LinearFeatureModel(dim, features=PolynomialBasis.generate(int(policy), in_dim=dim))


def variant_name(policy, method: str, pca) -> str:
    """``<policy>_<mle|map>_<pca>``, e.g. ``poly1_mle_pca0.99``, ``diagonal_map_none``."""
    pol = "diagonal" if policy == "diagonal" else f"poly{int(policy)}"
    return f"{pol}_{method.removeprefix('some_irl_')}_{'none' if pca is None else f'pca{pca:g}'}"


def phase1(model, demos, method: str, std: float, prior: NormalWishartPrior | None = None, singular: str = "pinv",
           rank_tol: float = 1e-10):
    """``(theta [..., N, P], (mean, cov) or None, info)``: the per-trajectory fits and, for MAP, its
    distribution (for MLE the Gaussian is fitted later, on the unprojected parameters only).  ``info``:
    ``singular`` (how many trajectories have a rank-deficient ``A_i``), and for MAP ``iterations`` and
    ``converged`` of Algorithm 2.  ``std = 0`` (noiseless experts) is MLE only."""
    terms = normal_equations(model, demos, std if std > 0 else 1.0)
    info = {"singular": int(rank_deficient(terms[0], rank_tol).sum())}
    if method == "some_irl_mle":
        return mle_params(model, demos, std if std > 0 else 1.0, rank_tol, singular, terms=terms), None, info
    res = map_params(model, demos, std, prior, terms=terms)
    return res.theta, (res.mean, res.cov), {**info, "iterations": res.n_iter, "converged": res.converged}


def _phase2(theta, Phi, dist, pca, whiten: bool, baseline: str, tol: dict) -> tuple[torch.Tensor, int]:
    """``(omega [K], kept components)`` of one repetition: the Gaussian of the (projected) parameters,
    then the SOME-IRL QP; a fit that is not possible raises :class:`~irl.errors.DemonstrationError`."""
    if pca is None:
        mean, cov = dist if dist is not None else fit_gaussian(theta)
        z, kept = theta, theta.shape[-1]
    else:
        p = PCA(int(pca) if pca >= 1 else float(pca), whiten=whiten)
        z = p.fit_transform(theta)
        mean, cov, kept = *p.distribution(), p.n_kept
    M, _ = some_irl_terms(z, Phi, mean, cov, baseline)
    return solve_some_irl(M, None, Phi, **tol).omega, kept


def _data(c: dict, dim: int, N: int, mu: torch.Tensor, seed: int):
    R, T, std = int(c["repetitions"]), int(c["horizon"]), float(c["expert_std"])
    g = generator(seed, dim, N, 7)
    theta = mu + math.sqrt(float(c["expert_var"])) * torch.randn(R, N, dim, generator=g, dtype=torch.float64)
    env = LQREnv([R, N], dim=dim, dtype=torch.float64, seed=env_seed(seed, dim, N, 7), start=c["start"],
                 x0=float(c["x0"]), start_range=float(c["start_range"]), horizon=T, gamma=float(c["gamma"]))

    def act(x, t):
        u = theta * x
        return u + std * torch.randn(x.shape, generator=g, dtype=torch.float64) if std > 0 else u

    demos, Phi = rollout(env, act, T, LQRFeatures(dim), float(c["gamma"]))
    return demos, Phi, theta


def _one_count(c: dict, dim: int, N: int, omega, mu, seed: int, timer: Timer) -> dict:
    R, std = int(c["repetitions"]), float(c["expert_std"])
    demos, Phi, theta_true = _data(c, dim, N, mu, seed)
    p = c["map_prior"]
    prior = NormalWishartPrior(p["mean"], p["kappa"], p["dof"], p["cov"])
    tol = dict(constant_tol=float(c["drop"]["constant_tol"]), unseen_tol=float(c["drop"]["unseen_tol"]))
    out = {}
    for policy in c["policies"]:
        model = policy_model(policy, dim)
        chunk = max(1, _BUDGET // (N * demos.horizon * dim * model.n_params * 8))
        fits = {}
        for method in [m for m in METHODS if m in c["methods"]]:
            with timer(variant_name(policy, method, None).rsplit("_", 1)[0]):
                parts = []
                for r0 in range(0, R, chunk):
                    sl = slice(r0, min(R, r0 + chunk))
                    d = Demonstrations(demos.observation[sl], demos.action[sl], demos.next_observation[sl],
                                       source="LQR experts")
                    parts.append(phase1(model, d, method, std, prior, c["singular"]))
                theta = torch.cat([q[0] for q in parts])
                dist = None if parts[0][1] is None else tuple(torch.cat([q[1][k] for q in parts]) for k in (0, 1))
                info = {"singular": sum(q[2]["singular"] for q in parts)}
                if method == "some_irl_map":
                    info.update(iterations=max(q[2]["iterations"] for q in parts),
                                converged=all(q[2]["converged"] for q in parts))
                fits[method] = (theta, dist, info)
        diag = {"n_params": model.n_params, "singular_trajectories": next(iter(fits.values()))[2]["singular"]}
        if policy == "diagonal":
            diag["theta_error"] = {m: float((f[0] - theta_true).norm(dim=-1).mean()) for m, f in fits.items()}
        if len(fits) == 2:   # how far MAP moves each theta_i from its MLE, relative to the MLE spread
            (tl, _, _), (tm, _, _) = fits["some_irl_mle"], fits["some_irl_map"]
            spread = (tl - tl.mean(-2, keepdim=True)).norm(dim=-1).mean()
            diag["map_shift"] = float((tm - tl).norm(dim=-1).mean() / spread)
        for method, (theta, dist, info) in fits.items():
            for pca in c["pca"]:
                name = variant_name(policy, method, pca)
                errs, kept = [], []
                with timer(name):
                    for r in range(R):
                        try:
                            w, q = _phase2(theta[r], Phi[r], None if dist is None else (dist[0][r], dist[1][r]), pca,
                                           bool(c["whiten"]), c["baseline"], tol)
                            errs.append(float((w - omega).norm()))
                            kept.append(q)
                        except DemonstrationError:
                            errs.append(math.nan)
                out[name] = {"errors": errs, "kept": kept, **diag,
                             **({"map_iterations": info["iterations"], "map_converged": info["converged"]}
                                if method == "some_irl_map" else {})}
    return out


def run_unknown_policy(c: dict, seed: int, log=print):
    """The sweep; returns ``(results, figures)`` with ``figures = {file name: PNG bytes}``."""
    from .unknown_policy_plots import error_panels

    timer, problems, figures = Timer(), {}, {}
    counts = [int(n) for n in c["counts"]]
    for dim in c["dims"]:
        dim, tag = int(dim), f"{int(dim)}d"
        omega = torch.as_tensor(c["omega"][f"dim{dim}"], dtype=torch.float64)
        mu = expert_gains(dim, omega, float(c["gamma"]))
        variants = {}
        for N in counts:
            one = _one_count(c, dim, N, omega, mu, seed, timer)
            for name, v in one.items():
                e = variants.setdefault(name, {"n_params": v["n_params"], "error": {}, "pca_kept": {},
                                               "singular_trajectories": {}})
                e["error"][str(N)] = stats(v["errors"])
                e["pca_kept"][str(N)] = (sum(v["kept"]) / len(v["kept"])) if v["kept"] else None
                e["singular_trajectories"][str(N)] = v["singular_trajectories"]
                for k in ("theta_error", "map_shift", "map_iterations", "map_converged"):
                    if k in v:
                        e.setdefault(k, {})[str(N)] = v[k]
            log(f"irl_unknown_policy {tag} N={N:<5d} " + "  ".join(
                f"{k} {stats(v['errors'])['mean'] if stats(v['errors'])['n'] else float('nan'):.4f}"
                for k, v in one.items()))
        for v in variants.values():
            v["mean_error"] = [v["error"][str(n)]["mean"] for n in counts]
        problems[tag] = {"omega_true": omega.tolist(), "expert_gains": mu.tolist(), "variants": variants}
    for method in [m for m in METHODS if m in c["methods"]]:
        for pca in c["pca"]:
            name = variant_name(0, method, pca).split("_", 1)[1]
            figures[f"irl_unknown_policy_{name}.png"] = error_panels(problems, c["policies"], method, pca, counts)
    if len([m for m in METHODS if m in c["methods"]]) == 2:
        figures["irl_unknown_policy_mle_vs_map.png"] = error_panels(problems, c["policies"], None, c["pca"][0], counts)
    return {"problems": problems, "method_wall_s": timer.rounded()}, figures


def report_lines(summary: dict) -> list:
    """The mean-error table of every dimension and variant (``train.py`` prints it)."""
    counts, lines = summary["counts"], []
    for tag, p in summary["results"]["problems"].items():
        lines.append(f"  {tag} ||omega - omega*|| (failed data sets in brackets)")
        lines.append("    " + f"{'N':<26}" + "".join(f"{n:>11d}" for n in counts))
        for name, v in p["variants"].items():
            cells = []
            for n in counts:
                st = v["error"][str(n)]
                cell = (f"{st['mean']:.4f}" if st["n"] else "-") + (f"({st['failed']})" if st["failed"] else "")
                cells.append(f"{cell:>11}")
            lines.append("    " + f"{name:<26}" + "".join(cells))
    return lines


def check_unknown_policy_config(c: dict) -> None:
    """Raise ``ValueError`` naming the first bad key of the ``irl`` group (conf/irl/unknown_policy.yaml)."""
    _need(c, "counts", lambda v: isinstance(v, list) and v and all(_is_int(n) and n >= 2 for n in v),
          "a non-empty list of trajectory counts >= 2")
    _need(c, "repetitions", lambda v: _is_int(v) and v >= 1, "a positive int")
    _need(c, "gamma", lambda v: _is_num(v) and 0 < v <= 1, "a number in (0, 1]")
    _need(c, "horizon", lambda v: _is_int(v) and v >= 1, "a positive int")
    _need(c, "methods", lambda v: isinstance(v, list) and v and set(v) <= set(METHODS), f"a non-empty list of "
          f"{list(METHODS)}")
    _need(c, "baseline", lambda v: v in BASELINES, f"one of {list(BASELINES)}")
    _need(c, "drop.constant_tol", lambda v: _is_num(v) and v >= 0, "a number >= 0")
    _need(c, "drop.unseen_tol", lambda v: _is_num(v) and v >= 0, "a number >= 0")
    _need(c, "dims", lambda v: isinstance(v, list) and v and all(_is_int(d) and d >= 1 for d in v),
          "a non-empty list of positive state dimensions")
    for d in c["dims"]:
        _need(c, f"omega.dim{d}", lambda v: isinstance(v, list) and len(v) == d
              and all(_is_num(x) and x >= 0 for x in v) and abs(sum(v) - 1) < 1e-9,
              f"{d} non-negative weights summing to 1 (a point of the simplex)")
    _need(c, "start", lambda v: v in ("fixed", "uniform"), "fixed or uniform")
    _need(c, "x0", _is_num, "a number")
    _need(c, "start_range", lambda v: _is_num(v) and v > 0, "a positive number")
    _need(c, "expert_var", lambda v: _is_num(v) and v > 0, "a positive number")
    _need(c, "expert_std", lambda v: _is_num(v) and v >= 0, "a number >= 0 (0: deterministic experts)")
    _need(c, "policies", lambda v: isinstance(v, list) and v and all(p == "diagonal" or (_is_int(p) and 0 <= p <= 5)
                                                                    for p in v),
          "a non-empty list of polynomial degrees 0..5 and/or diagonal")
    _need(c, "pca", lambda v: isinstance(v, list) and v and all(
        p is None or (_is_int(p) and p >= 1) or (_is_num(p) and 0 < p < 1) for p in v),
        "a non-empty list of null (no PCA), component counts >= 1 or variance shares in (0, 1)")
    _need(c, "whiten", lambda v: isinstance(v, bool), "true or false")
    _need(c, "singular", lambda v: v in SINGULAR, f"one of {list(SINGULAR)}")
    _need(c, "map_prior.kappa", lambda v: _is_num(v) and v > 0, "a positive number")
    _need(c, "map_prior.cov", lambda v: _is_num(v) and v > 0, "a positive variance")
    _need(c, "map_prior.mean", _is_num, "a number (the prior mean of every policy parameter)")
    P = max(policy_model(p, int(d)).n_params for p in c["policies"] for d in c["dims"])
    _need(c, "map_prior.dof", lambda v: v is None or (_is_num(v) and v > P),
          f"null (P + 2) or a number > the largest number of policy parameters ({P})")
    if "some_irl_map" in c["methods"]:
        _need(c, "expert_std", lambda v: v > 0, "a positive action std with some_irl_map (a noiseless expert has "
              "no MAP: its likelihood is degenerate); drop some_irl_map from irl.methods or set irl.expert_std")
