"""The NLS experiment of thesis §5.6.2 (Fig. 5.8-5.10): 5x5 Gaussian RBF reward features over
``[-3, 3]^2``, experts ``u = theta_i' x`` with ``theta_i ~ N([6.5178, -2.5994], 0.1 I)`` (known
distribution), reward recovered by plain / Hessian-constrained / curvature-constrained SOME-IRL and
by GIRL (one Gaussian expert with the mean gains), for a sweep of trajectory counts.

Metrics per method and count, over ``repetitions`` data sets:

* ``feature_error``: ``||Phi(imitator) - Phi(experts)||``, the feature expectations of the policy
  that is optimal for the recovered reward against the experts' mean (Fig. 5.10).  *Departure:* the
  thesis trains the imitator with a policy-gradient learner (*orig*: GPOMDP, 400 x 100 episodes);
  here it is the best deterministic linear gain of a fixed grid (``irl.imitator``), whose feature
  expectations are estimated once by Monte Carlo and shared by every recovered reward: exact within
  the grid, deterministic, and far cheaper than a policy-gradient run per recovered reward;
* ``weight_error``: ``||omega - e_c||`` against the nearest representable reward, all weight on the
  central feature (Fig. 5.8; the thesis calls it the error of the reward parameters).

An infeasible Hessian or curvature constraint is, with ``on_infeasible: relax``, retried once at
``relax_fraction`` of the lowest reachable value (counted in ``relaxed``); if even that fails the run
counts as ``failed`` (``raise`` stops the sweep with the solver's message instead).
"""
from __future__ import annotations

import math

import torch

from envs.nls import NLSEnv
from hcgl_torchrl.features import GaussianRBF

from ..features import StateFeatures
from ..models import LinearFeatureModel
from ..phase2 import solve_girl, solve_some_irl, some_irl_terms
from ..phase2.gradients import GPOMDPAccumulator
from .common import Timer, env_seed, generator, rollout, solve_or_relax, stats
from .plots import error_vs_count, reward_maps

__all__ = ["METHODS", "run_nls", "imitator_features"]

METHODS = ("some_irl", "some_irl_hessian", "some_irl_curvature", "girl")


def _env(c, batch, seed):
    e = c["env"]
    return NLSEnv(batch, dtype=torch.float64, seed=seed, coupling=float(e["coupling"]),
                  shared_noise=bool(e["shared_noise"]), noise_std=float(e["noise_std"]),
                  horizon=int(c["horizon"]), gamma=float(c["gamma"]))


def imitator_features(c: dict, feats, seed: int):
    """``(gains [C, 2], Phi [C, K])``: the candidate imitators and their mean feature returns."""
    im = c["imitator"]
    axes = [torch.linspace(float(lo), float(hi), int(n), dtype=torch.float64)
            for lo, hi, n in zip(im["low"], im["high"], im["n"])]
    gains = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    act = lambda x, t: (gains.unsqueeze(1) * x).sum(-1, keepdim=True)  # noqa: E731
    env = _env(c, [gains.shape[0], int(im["rollouts"])], env_seed(seed, 99))
    _, Phi = rollout(env, act, int(c["horizon"]), feats, float(c["gamma"]), keep=False)
    return gains, Phi.mean(1)


def run_nls(c: dict, seed: int, log=print):
    timer = Timer()
    R, T, gamma = int(c["repetitions"]), int(c["horizon"]), float(c["gamma"])
    f = c["features"]
    rbf = GaussianRBF.generate(f["n"], f["low"], f["high"])
    feats = StateFeatures(rbf, on=f["evaluated_on"])
    K = feats.n_features
    centre = int(torch.cdist(rbf.centers, torch.zeros(1, 2, dtype=torch.float64))[:, 0].argmin())
    e_c = torch.zeros(K, dtype=torch.float64)
    e_c[centre] = 1.0
    mu = torch.as_tensor(c["expert_mean"], dtype=torch.float64)
    var = float(c["expert_var"])
    eye = torch.eye(2, dtype=torch.float64)
    mean, cov = mu.expand(R, 2), (var * eye).expand(R, 2, 2)
    model = LinearFeatureModel(1, in_dim=2)
    methods = [m for m in METHODS if m in c["methods"]]
    tol = dict(constant_tol=float(c["drop"]["constant_tol"]), unseen_tol=float(c["drop"]["unseen_tol"]))
    policy = c["constraints"]
    with timer("imitator_grid"):
        gains, PhiC = imitator_features(c, feats, seed)
    counts = [int(n) for n in c["counts"]]
    fe_err = {m: {} for m in methods}
    w_err = {m: {} for m in methods}
    status = {m: {} for m in methods}
    last_omega = {m: [] for m in methods}
    for N in counts:
        g = generator(seed, N, 1)
        theta = mu + math.sqrt(var) * torch.randn(R, N, 2, generator=g, dtype=torch.float64)
        _, Phi = rollout(_env(c, [R, N], env_seed(seed, N, 1)), lambda x, t: (theta * x).sum(-1, keepdim=True),
                         T, feats, gamma, keep=False)
        fe_expert = Phi.mean(1)                                                     # [R, K]
        omegas = {}
        with timer("some_irl_terms"):
            M, H = some_irl_terms(theta, Phi, mean, cov, c["baseline"], hessian=True)
        for m in methods:
            if m == "girl":
                continue
            con = {"some_irl": "none", "some_irl_hessian": "hessian", "some_irl_curvature": "curvature"}[m]
            eps = None if con == "none" else float(policy[con]["eps"])
            ws, st = [], {"ok": 0, "relaxed": 0, "failed": 0}
            with timer(m):
                for r in range(R):
                    if con == "none":
                        est, s = solve_some_irl(M[r], None, Phi[r], **tol), "ok"
                    else:
                        est, _, s = solve_or_relax(
                            lambda e: solve_some_irl(M[r], H[r], Phi[r], con, e, **tol), eps,
                            policy["on_infeasible"], float(policy["relax_fraction"]))
                    st[s] += 1
                    ws.append(torch.full((K,), float("nan"), dtype=torch.float64) if est is None else est.omega)
            omegas[m], status[m][str(N)] = torch.stack(ws), st
        if "girl" in methods:
            g2 = generator(seed, N, 2)
            std = float(c["girl_std"])
            acc = GPOMDPAccumulator(gamma)
            ones = torch.ones(R, N, 1, dtype=torch.bool)
            act = lambda x, t: (mu * x).sum(-1, keepdim=True) + std * torch.randn(  # noqa: E731
                *x.shape[:-1], 1, generator=g2, dtype=torch.float64)
            observe = lambda t, x, u, x2, phi: acc.add(model.score(x, u, mu, std).unsqueeze(-2),  # noqa: E731
                                                       phi.unsqueeze(-2), ones)
            _, PhiG = rollout(_env(c, [R, N], env_seed(seed, N, 2)), act, T, feats, gamma, keep=False, on_step=observe)
            with timer("girl"):
                MG = acc.matrix()
                omegas["girl"] = torch.stack([solve_girl(MG[r], PhiG[r], **tol).omega for r in range(R)])
            status["girl"][str(N)] = {"ok": R, "relaxed": 0, "failed": 0}
        for m in methods:
            w = omegas[m]
            ok = torch.isfinite(w).all(-1)
            best = (torch.nan_to_num(w) @ PhiC.T).argmax(-1)                       # imitator per run
            fe = torch.where(ok, (PhiC[best] - fe_expert).norm(dim=-1), torch.nan)
            fe_err[m][str(N)] = stats(fe)
            w_err[m][str(N)] = stats(torch.where(ok, (w - e_c).norm(dim=-1), torch.nan))
            if N == counts[-1]:
                last_omega[m] = w[ok]
        log(f"irl_nls N={N:<6d} " + "  ".join(f"{m} {fe_err[m][str(N)]['mean'] or float('nan'):.3f}" for m in methods))
    figures = {
        "nls_feature_error.png": error_vs_count(fe_err, methods, counts, "NLS feature-expectation error "
                                                "(thesis Fig. 5.10)", "||Phi(imitator) - Phi(experts)||"),
        "nls_weight_error.png": error_vs_count(w_err, methods, counts, "NLS reward weights vs the central "
                                               "feature (thesis Fig. 5.8)", "||omega - e_centre||"),
    }
    lo, hi = [float(v) for v in f["low"]], [float(v) for v in f["high"]]
    gx = torch.linspace(lo[0], hi[0], 61, dtype=torch.float64)
    gy = torch.linspace(lo[1], hi[1], 61, dtype=torch.float64)
    X = torch.stack(torch.meshgrid(gx, gy, indexing="xy"), -1)                      # [ny, nx, 2]
    phiX = rbf(X)
    maps = {m: (phiX @ last_omega[m].mean(0)).numpy() for m in methods if last_omega[m].numel()}
    figures["nls_reward_maps.png"] = reward_maps(maps, (lo[0], hi[0], lo[1], hi[1]),
                                                 f"NLS mean recovered reward, N = {counts[-1]} (thesis Fig. 5.9)")
    mean_fe = {m: [fe_err[m][str(n)]["mean"] for n in counts] for m in methods}
    res = {"feature_error": fe_err, "weight_error": w_err, "constraint_status": status,
           "mean_feature_error": mean_fe, "central_feature": centre,
           "mean_omega_last_count": {m: (last_omega[m].mean(0).tolist() if last_omega[m].numel() else None)
                                     for m in methods},
           "imitator_candidates": int(gains.shape[0]), "method_wall_s": timer.rounded()}
    return res, figures
