"""The LQR experiments of thesis §5.6.1 (Fig. 5.3-5.6): recover ``omega*`` of the reward family
``r = -x'Q(omega)x - u'R(omega)u`` from experts whose diagonal gains are spread around the
Riccati-optimal ones, for a sweep of trajectory counts ``N`` with ``repetitions`` independent data
sets each (batched: one ``[repetitions, N]`` environment per count).

Methods (``irl.methods``), error ``||omega - omega*||``:

* ``some_irl``: SOME-IRL with the known distribution: ``theta_i ~ N(theta*, var I)`` acting
  deterministically (``u = theta_i * x``), ``p(theta | rho)`` and the ``theta_i`` given;
* ``em_irl``: EM-IRL on the same data;
* ``girl``: GIRL with the exact policy of one expert, ``u ~ N(theta* x, girl_std^2)``;
* ``some_irl_mle`` / ``some_irl_map``: stochastic experts (``u ~ N(theta_i * x, stochastic_std^2)``),
  phase 1 by MLE or MAP on the observed states and actions, then SOME-IRL on the estimates.
"""
from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["METHODS", "DEFAULT_OMEGA", "LQRFeatures", "lqr_basis", "expert_gains", "run_lqr"]

METHODS = ("some_irl", "em_irl", "girl", "some_irl_mle", "some_irl_map")
#: The thesis's true reward weights ``omega*`` per state dimension (orig), the default of ``irl.omega``
#: and of ``python -m irl.experiments.generate lqr``.
DEFAULT_OMEGA = {2: [0.3, 0.7], 3: [0.2, 0.7, 0.1]}


def lqr_basis(dim: int, dtype=torch.float64):
    """``(Q_k, R_k)`` ``[dim, dim, dim]``: ``Q_k`` diagonal with 0.9 at ``(k, k)`` and 0.1 elsewhere, ``R_k``
    with 0.1 and 0.9 (thesis §5.6.1): the basis of :func:`envs.lqr.lqr_irl_matrices`, built here on torch
    alone so that reading the reward features (``python -m irl.cli --features conf/irl/features/lqr2.yaml``)
    does not import the environments and TorchRL; the tests check the two are equal."""
    on_k = torch.eye(int(dim), dtype=torch.bool)
    hi, lo = torch.tensor(0.9, dtype=dtype), torch.tensor(0.1, dtype=dtype)
    return torch.diag_embed(torch.where(on_k, hi, lo)), torch.diag_embed(torch.where(on_k, lo, hi))


class LQRFeatures(nn.Module):
    """The LQR reward features of thesis §5.6.1, ``phi_k(x, u, x') = -x'Q_k x - u'R_k u`` for ``k < dim``,
    with the IRL basis :func:`lqr_basis` (that of :func:`envs.lqr.lqr_irl_matrices`; the reward of thesis
    Appendix A.1 is ``phi' omega``); a reward-feature module of :mod:`irl.features`."""

    def __init__(self, dim: int):
        super().__init__()
        Qk, Rk = lqr_basis(int(dim))
        self.register_buffer("Qk", Qk)
        self.register_buffer("Rk", Rk)
        # the basis is diagonal: x'Q_k x = sum_i Q_k[i, i] x_i^2 (a matmul, several times cheaper than the
        # quadratic-form einsum over every (i, j); the streamed rollouts evaluate it at every step)
        self.register_buffer("q", torch.diagonal(Qk, dim1=-2, dim2=-1).T.contiguous())   # [dim, K]
        self.register_buffer("r", torch.diagonal(Rk, dim1=-2, dim2=-1).T.contiguous())
        self.n_features = self.in_dim = int(dim)

    def forward(self, x, u, x_next):
        if x.shape[-1] != self.in_dim or u.shape[-1] != self.in_dim:
            raise ValueError(f"LQRFeatures: expected states and actions of size {self.in_dim}, got "
                             f"{list(x.shape)} and {list(u.shape)}")
        if x.device.type == "cpu" and x.dtype == u.dtype == torch.float64 and not (x.requires_grad or u.requires_grad):
            # the same expression in numpy, on the tensors' memory: its small matmuls cost a fraction of
            # torch's per call, and the streamed rollouts call this once per step
            xn, un = x.numpy(), u.numpy()
            return torch.from_numpy(-((xn * xn) @ self.q.numpy() + (un * un) @ self.r.numpy()))
        return -((x * x) @ self.q.to(x.dtype) + (u * u) @ self.r.to(u.dtype))


def expert_gains(dim: int, omega, gamma: float) -> torch.Tensor:
    """The Riccati-optimal diagonal gains ``theta*`` (``u = theta* * x``) for ``omega`` (A = B = I)."""
    from envs.lqr import lqr_irl_matrices, riccati_gain

    Q, R = lqr_irl_matrices(dim, omega)
    eye = torch.eye(dim, dtype=torch.float64)
    K = riccati_gain(eye, eye, Q, R, gamma)
    return -torch.diagonal(K).clone()


def _errors(estimates, omega):
    return torch.stack([(e.omega - omega).norm() for e in estimates])


def _one_count(c: dict, dim: int, N: int, omega: torch.Tensor, mu: torch.Tensor, seed: int, timer) -> dict:
    from envs.lqr import LQREnv

    from ..models import DiagonalGainModel
    from ..phase1 import NormalWishartPrior, fit_gaussian, map_params, mle_params
    from ..phase2 import em_irl, solve_girl, solve_some_irl, some_irl_terms
    from ..phase2.gradients import GPOMDPAccumulator, reinforce_matrix
    from .common import env_seed, generator, rollout

    R, T, gamma = int(c["repetitions"]), int(c["horizon"]), float(c["gamma"])
    feats, model = LQRFeatures(dim), DiagonalGainModel(dim)
    eye = torch.eye(dim, dtype=torch.float64)
    var = float(c["expert_var"])
    mean, cov = mu.expand(R, dim), (var * eye).expand(R, dim, dim)
    tol = dict(constant_tol=float(c["drop"]["constant_tol"]), unseen_tol=float(c["drop"]["unseen_tol"]))

    def env(stream):
        return LQREnv([R, N], dim=dim, dtype=torch.float64, seed=env_seed(seed, dim, N, stream),
                      start=c["start"], x0=float(c["x0"]), start_range=float(c["start_range"]), horizon=T,
                      gamma=gamma)

    methods, out = set(c["methods"]), {}
    if methods & {"some_irl", "em_irl"}:
        g = generator(seed, dim, N, 1)
        theta = mu + math.sqrt(var) * torch.randn(R, N, dim, generator=g, dtype=torch.float64)
        _, Phi = rollout(env(1), lambda x, t: theta * x, T, feats, gamma, keep=False)
        if "some_irl" in methods:
            with timer("some_irl"):
                M, _ = some_irl_terms(theta, Phi, mean, cov, c["baseline"])
                out["some_irl"] = _errors([solve_some_irl(M[r], None, Phi[r], **tol) for r in range(R)], omega)
        if "em_irl" in methods:
            with timer("em_irl"):
                out["em_irl"] = _errors([em_irl(theta[r], Phi[r], mu, var * eye, float(c["emirl_beta"]), **tol)
                                         for r in range(R)], omega)
    if "girl" in methods:
        g = generator(seed, dim, N, 2)
        std = float(c["girl_std"])
        gp, S = GPOMDPAccumulator(gamma), [0.0]
        ones = torch.ones(R, N, 1, dtype=torch.bool)

        def observe(t, x, u, x2, phi):
            psi = model.score(x, u, mu, std)
            if c["girl_estimator"] == "gpomdp":
                gp.add(psi.unsqueeze(-2), phi.unsqueeze(-2), ones)
            else:
                S[0] = S[0] + psi

        act = lambda x, t: mu * x + std * torch.randn(x.shape, generator=g, dtype=torch.float64)  # noqa: E731
        _, Phi = rollout(env(2), act, T, feats, gamma, keep=False, on_step=observe)
        with timer("girl"):
            M = gp.matrix() if c["girl_estimator"] == "gpomdp" else reinforce_matrix(S[0], Phi)
            out["girl"] = _errors([solve_girl(M[r], Phi[r], **tol) for r in range(R)], omega)
    if methods & {"some_irl_mle", "some_irl_map"}:
        g = generator(seed, dim, N, 3)
        std = float(c["stochastic_std"])
        theta = mu + math.sqrt(var) * torch.randn(R, N, dim, generator=g, dtype=torch.float64)
        act = lambda x, t: theta * x + std * torch.randn(x.shape, generator=g, dtype=torch.float64)  # noqa: E731
        demos, Phi = rollout(env(3), act, T, feats, gamma, keep=True)
        if "some_irl_mle" in methods:
            with timer("some_irl_mle"):
                th = mle_params(model, demos, std)
                m, cv = fit_gaussian(th)
                M, _ = some_irl_terms(th, Phi, m, cv, c["baseline"])
                out["some_irl_mle"] = _errors([solve_some_irl(M[r], None, Phi[r], **tol) for r in range(R)], omega)
        if "some_irl_map" in methods:
            with timer("some_irl_map"):
                p = c["map_prior"]
                res = map_params(model, demos, std, NormalWishartPrior(p["mean"], p["kappa"], p["dof"], p["cov"]))
                M, _ = some_irl_terms(res.theta, Phi, res.mean, res.cov, c["baseline"])
                out["some_irl_map"] = _errors([solve_some_irl(M[r], None, Phi[r], **tol) for r in range(R)], omega)
    return out


def run_lqr(c: dict, seed: int, log=print):
    """The sweep; returns ``(results, figures)`` with ``figures = {file name: PNG bytes}``."""
    from .common import Timer, stats
    from .config import lqr_omega
    from .plots import error_vs_count

    timer, results, figures = Timer(), {}, {}
    counts = [int(n) for n in c["counts"]]
    methods = [m for m in METHODS if m in c["methods"]]
    omegas = lqr_omega(c)
    for dim in c["dims"]:
        tag = f"{int(dim)}d"
        omega = torch.tensor(omegas[int(dim)], dtype=torch.float64)
        mu = expert_gains(int(dim), omega, float(c["gamma"]))
        errs = {m: {} for m in methods}
        for N in counts:
            one = _one_count(c, int(dim), N, omega, mu, seed, timer)
            for m in methods:
                errs[m][str(N)] = stats(one[m])
            log(f"irl_lqr {tag} N={N:<5d} " + "  ".join(f"{m} {errs[m][str(N)]['mean']:.4f}" for m in methods))
        results[tag] = {"omega_true": omega.tolist(), "expert_gains": mu.tolist(), "error": errs,
                        "mean_error": {m: [errs[m][str(n)]["mean"] for n in counts] for m in methods}}
        known = [m for m in ("some_irl", "girl", "em_irl") if m in methods]
        if known:
            figures[f"lqr_{tag}_some_irl_vs_girl.png"] = error_vs_count(
                errs, known, counts, f"{tag} LQR, exact policy (thesis Fig. 5.{3 if dim == 2 else 4})",
                "||omega - omega*||")
        est = [m for m in ("some_irl_mle", "some_irl_map") if m in methods]
        if est:
            figures[f"lqr_{tag}_mle_vs_map.png"] = error_vs_count(
                errs, est, counts, f"{tag} LQR, stochastic experts (thesis Fig. 5.{5 if dim == 2 else 6})",
                "||omega - omega*||")
    return {"problems": results, "method_wall_s": timer.rounded()}, figures
