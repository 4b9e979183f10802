"""The ship-steering IRL experiment of thesis §5.6.3 (Fig. 5.12, 5.13): SOME-IRL plain / Hessian /
curvature against CSI and SCIRL on the *difficult* preset, run by ``python train.py +exp=irl_ship``.

Protocol (conf/irl/ship.yaml; where the thesis is silent the choice is ours and said so):

1. **Experts' mean.** REINFORCE (:func:`.ship_rl.train_reinforce`: the library's
   :class:`~hcgl_torchrl.learners.REINFORCE` fed by :class:`~hcgl_torchrl.learners.EpisodeRunner`)
   trains a linear policy over 3x3x6x2 Gaussian RBFs (25% overlap) on the true reward from
   ``theta = 0``; its parameters are ``theta_R``.
2. **Demonstrations.** For each trajectory count ``N`` and repetition, experts ``theta_i ~ N(theta_R,
   0.1 I)`` act deterministically, one trajectory each, from the fixed start (``horizon`` steps at most).
3. **Reward recovery** on each data set, with reward features 20x20 tiles over ``(x, y)``:
   SOME-IRL (the experts' distribution ``N(theta_R, 0.1 I)`` and their ``theta_i`` known, as in the
   thesis's synthetic set-up; feature returns computed from the demonstrations) plain / Hessian /
   curvature (:mod:`irl.phase2.someirl`); CSI and SCIRL (:mod:`irl.baselines`) on the actions put into
   10 uniform bins, the classifier's features being the policy's RBFs.  Rewards are scaled to unit L1
   norm (SOME-IRL's already are).  Each method is timed and its peak memory measured (peak resident
   set above the start of its call, :class:`.ship_data.PeakRSS`; glibc's mmap threshold fixed so freed
   tensors leave the resident set) from the demonstrations in memory to its reward weights.
4. **Metric** (thesis): REINFORCE trains a policy of the same family on each recovered reward (all of
   them at once, batched over runs, each run with its reward ``phi(x)' omega_r``
   (:class:`~hcgl_torchrl.learners.LinearReward`), same budget and start ``theta = 0``); its feature
   expectations --
   the deterministic final policy's discounted tile-feature returns -- are compared with the experts'
   mean: ``||Phi(imitator) - mean_i Phi_i||_2``.  The same error of ``theta_R`` itself (the policy
   REINFORCE found on the true reward) is the reference line.
5. **RBF variant** (Fig. 5.13): at the largest count, the SOME-IRL variants with 20x20 RBF reward
   features; trajectories of their imitators are drawn with the experts'.

Budget vs the thesis: see docs/irl_ship.md (fewer REINFORCE iterations, horizon 400 instead of 5000,
counts 10-100 and 2 repetitions by default).
"""
from __future__ import annotations

import math
import time

import torch

from ..baselines import ActionBins, csi, scirl, step_data
from ..data import Demonstrations
from ..errors import IRLSolverError
from ..features import StateFeatures, active_features, feature_returns, features_at, time_chunk
from ..phase2 import solve_some_irl, some_irl_terms
from ..phase2.hessian_cuts import IterationCapError, hessian_cuts
from .common import env_seed, generator, solve_or_relax, stats
from .config import _need
from .ship_data import PeakRSS, fix_malloc_threshold
from .ship_rl import evaluate, expert_params, linear_reward, make_env, policy_features, reward_features, train_reinforce

__all__ = ["METHODS", "run_ship", "check_ship_config"]

METHODS = ("some_irl", "some_irl_hessian", "some_irl_curvature", "csi", "scirl")
_CON = {"some_irl": "none", "some_irl_hessian": "hessian", "some_irl_curvature": "curvature"}


# ---------------------------------------------------------------------------------------- config
def _int(v, lo=1):
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def _pos(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def check_ship_config(c: dict) -> None:
    """Raise ``ValueError`` naming the first bad key of the ``irl`` group of ``+exp=irl_ship``."""
    from ..phase2.gradients import BASELINES

    _need(c, "experiment", lambda v: v == "ship", "ship")
    _need(c, "counts", lambda v: isinstance(v, list) and v and all(_int(n, 2) for n in v), "a non-empty list of ints >= 2")
    _need(c, "repetitions", _int, "a positive int")
    _need(c, "gamma", lambda v: _pos(v) and v < 1, "a number in (0, 1)")
    _need(c, "horizon", lambda v: _int(v, 2), "an int >= 2")
    _need(c, "methods", lambda v: isinstance(v, list) and v and set(v) <= set(METHODS), f"a non-empty list of {list(METHODS)}")
    _need(c, "baseline", lambda v: v in BASELINES, f"one of {list(BASELINES)}")
    _need(c, "expert.var", _pos, "a positive number (the experts' parameter variance)")
    _need(c, "expert.policy_rbf", lambda v: isinstance(v, list) and len(v) == 4 and all(_int(n) for n in v),
          "four positive ints (RBFs per state dimension)")
    for grp in ("expert.reinforce", "imitator"):
        _need(c, f"{grp}.iterations", lambda v: _int(v, 0), "an int >= 0")
        _need(c, f"{grp}.n_episodes", lambda v: _int(v, 2), "an int >= 2")
        _need(c, f"{grp}.std", _pos, "a positive exploration std")
        _need(c, f"{grp}.eps", _pos, "a positive adaptive step bound")
    _need(c, "reward_features.kind", lambda v: v in ("tiles", "rbf"), "tiles or rbf")
    _need(c, "reward_features.n", lambda v: isinstance(v, list) and len(v) == 2 and all(_int(n) for n in v), "two positive ints")
    for k in ("hessian", "curvature"):
        _need(c, f"constraints.{k}.eps", _pos, "a positive number")
    _need(c, "constraints.hessian.time_limit_s", _pos, "a positive number of seconds (a safety net that raises)")
    _need(c, "constraints.hessian.max_iter", _int, "a positive int (cutting-plane QP iterations)")
    _need(c, "constraints.hessian.lp_max_iter", _int, "a positive int (feasibility LP iterations)")
    _need(c, "constraints.hessian.tol", _pos, "a positive tolerance on lambda_max")
    _need(c, "constraints.curvature.max_iter", _int, "a positive int (SLSQP iterations)")
    _need(c, "constraints.hessian.solver", lambda v: v in ("cuts", "sdp"),
          "cuts (cutting planes, irl/phase2/hessian_cuts.py) or sdp (cvxpy, irl/phase2/solvers.py)")
    _need(c, "constraints.on_infeasible", lambda v: v in ("relax", "skip", "raise"), "relax, skip or raise")
    _need(c, "constraints.relax_fraction", lambda v: _pos(v) and v <= 1, "a number in (0, 1]")
    _need(c, "classifiers.bins", lambda v: _int(v, 2), "an int >= 2 (action bins)")
    _need(c, "classifiers.lam", _pos, "a positive L2 weight")
    _need(c, "classifiers.iterations", lambda v: _int(v, 1), "a positive int")
    _need(c, "classifiers.ridge", lambda v: isinstance(v, (int, float)) and v >= 0, "a number >= 0")
    _need(c, "classifiers.heuristic", lambda v: isinstance(v, bool), "true or false")
    _need(c, "rbf_variant.methods", lambda v: isinstance(v, list) and set(v) <= set(_CON),
          f"a list of {list(_CON)} (empty: no RBF variant)")
    _need(c, "drop.constant_tol", lambda v: isinstance(v, (int, float)) and v >= 0, "a number >= 0")
    _need(c, "drop.unseen_tol", lambda v: isinstance(v, (int, float)) and v >= 0, "a number >= 0")
    _need(c, "save_demonstrations", lambda v: isinstance(v, bool), "true or false")
    _need(c, "policy_excitation_tol", lambda v: isinstance(v, (int, float)) and 0 <= v < 1, "a number in [0, 1)")


# ---------------------------------------------------------------------------------------- methods
def _normalised(w: torch.Tensor) -> torch.Tensor:
    s = float(w.abs().sum())
    return w / s if s > 0 and math.isfinite(s) else torch.full_like(w, float("nan"))


def _feature_returns(demos, feats, gamma, budget: int = 1 << 17):
    """:func:`irl.features.feature_returns` a few steps at a time with a smaller chunk (``budget`` numbers,
    1 MiB, instead of 32 MiB): SOME-IRL's memory is then that of its matrices, not of a feature chunk."""
    c = time_chunk(demos, feats.n_features, budget)
    out = None
    for t0 in range(0, demos.horizon, c):
        phi = features_at(demos, feats, slice(t0, t0 + c))
        part = torch.einsum("ntk,t->nk", phi, gamma ** torch.arange(t0, t0 + phi.shape[-2], dtype=torch.float64))
        out = part if out is None else out.add_(part)
    return out


def _excited(demos, pfeat, tol: float, budget: int = 1 << 17) -> torch.Tensor:
    """Policy parameters the demonstrations excite: ``sum_t f_p(x_t)^2 >= tol * max_p'`` over all steps
    (the diagonal of the policy's information matrix ``sum_t Psi_t' Psi_t``).  An RBF the ships never come
    near leaves the return flat along its parameter, so the true Hessian is singular there and the
    estimated one is noise; SOME-IRL then works on the marginal of ``N(theta_R, 0.1 I)`` over the excited
    parameters (the policy-parameter analogue of the *(orig)* drop of unseen reward features).
    ``tol = 0``: all parameters."""
    P = pfeat.n_features
    if tol <= 0:
        return torch.ones(P, dtype=torch.bool)
    c = time_chunk(demos, P, budget)
    energy = torch.zeros(P, dtype=torch.float64)
    for t0 in range(0, demos.horizon, c):
        f = pfeat(demos.observation[:, t0:t0 + c]).to(torch.float64) * demos.mask[:, t0:t0 + c].unsqueeze(-1)
        energy += (f * f).sum((0, 1))
    return energy >= tol * float(energy.max())


def _recover(method, c, demos, terminated, theta, mean, cov, pfeat, feats, bins):
    """Reward weights ``[K]`` (NaN if a constraint failed) and a status, from one data set."""
    gamma = float(c["gamma"])
    if method in _CON:
        con = _CON[method]
        Phi = _feature_returns(demos, feats, gamma)
        tol = dict(constant_tol=float(c["drop"]["constant_tol"]), unseen_tol=float(c["drop"]["unseen_tol"]))
        # the (orig) pre-processing first, then M and H of the active features only: every column of M and
        # every H_k depends on its own feature alone (baselines included), so this is the same as dropping
        # afterwards, with H [K_active, P, P] instead of [K, P, P]
        act = active_features(Phi, **tol)
        Pa = Phi[:, act.mask]
        e = _excited(demos, pfeat, float(c["policy_excitation_tol"]))
        M, H = some_irl_terms(theta[:, e], Pa, mean[e], cov[e][:, e], c["baseline"], hessian=con != "none")
        if con == "none":
            return act.expand(solve_some_irl(M, None, Pa, **tol).omega), "ok"
        pc = c["constraints"]
        if con == "hessian" and pc["hessian"]["solver"] == "cuts":
            ph = pc["hessian"]
            kw = dict(tol=float(ph["tol"]), max_iter=int(ph["max_iter"]), lp_max_iter=int(ph["lp_max_iter"]),
                      time_limit=float(ph["time_limit_s"]))

            def solve(e):
                try:
                    sol = hessian_cuts(M, H, e, **kw)
                except TimeoutError as err:      # the safety net: name the key that set it
                    raise TimeoutError(f"irl.constraints.hessian.time_limit_s: {err}") from None
                return act.expand(torch.as_tensor(sol.omega, dtype=torch.float64)), sol.describe()
        else:
            def solve(e):
                est = solve_some_irl(M, H, Pa, con, e, **tol, max_iter=int(pc["curvature"]["max_iter"]))
                return act.expand(est.omega), est.info.get("solver_status", "sdp")
        seen = []

        def tracked(e):                      # keep the solver's lowest reachable value and caps for the report
            try:
                return solve(e)
            except IRLSolverError as err:
                seen.append(err)
                raise

        out, used, status = solve_or_relax(tracked, float(pc[con]["eps"]), pc["on_infeasible"], float(pc["relax_fraction"]))
        what = "lambda_max" if con == "hessian" else "curvature"
        if status == "relaxed":
            status += f" to {what} <= {-used:.3g}"
        if seen and seen[0].best is not None:
            status += f" (lowest reachable {what} {seen[0].best:.3g})"
        if seen and isinstance(seen[0], IterationCapError):
            status += f" (first solve: iteration cap max_iter = {seen[0].iterations} reached)"
        elif seen and getattr(seen[0], "solver_note", None):
            status += f" (first solve: {seen[0].solver_note})"
        if out is None:
            return torch.full((feats.n_features,), float("nan"), dtype=torch.float64), status
        return out[0], f"{status}; {out[1]}"
    cl = c["classifiers"]
    data = step_data(demos, bins, terminated)
    if method == "csi":
        res = csi(data, pfeat, feats, bins, gamma, float(cl["lam"]), int(cl["iterations"]), float(cl["ridge"]),
                  bool(cl["heuristic"]))
    else:
        res = scirl(data, feats, bins, gamma, float(cl["lam"]), int(cl["iterations"]), bool(cl["heuristic"]))
    return _normalised(res.omega), f"accuracy {res.accuracy:.3f}"


def _warm_up():
    """Import the solvers and solve a tiny QP once, so no method's time or memory includes the imports."""
    import scipy.optimize  # noqa: F401

    from ..phase2.solvers import simplex_qp

    simplex_qp(torch.tensor([[1.0, -1.0, 0.5]], dtype=torch.float64))


def _measure(fn):
    with PeakRSS() as meter:
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
    return out, dt, meter.peak_bytes


def _split(demos: Demonstrations, terminated, Phi, reps: int, N: int):
    """One data set per repetition from a rollout of ``reps * N`` experts (time trimmed per set)."""
    out = []
    for r in range(reps):
        idx = torch.arange(r * N, (r + 1) * N)
        d = demos.select(idx)
        T = int(d.lengths.max())
        d = Demonstrations(d.observation[:, :T], d.action[:, :T], d.next_observation[:, :T], d.mask[:, :T],
                           params=d.params, source=f"ship experts (N = {N}, repetition {r})")
        out.append((d, terminated[idx], Phi[idx]))
    return out


# ---------------------------------------------------------------------------------------- runner
def run_ship(c: dict, seed: int, log=print):
    """The sweep (module docstring).  Returns ``(results, figures, save)``: ``save`` is ``(demos,
    terminated)`` of the largest data set (repetition 0) when ``save_demonstrations`` is on (the caller
    writes it to ``<run dir>/transitions`` once everything succeeded), else None."""
    from .ship_plots import cost_vs_count, error_vs_count, trajectories

    check_ship_config(c)
    fix_malloc_threshold()
    _warm_up()
    walls = {}
    t_all = time.perf_counter()
    H, gamma, reps = int(c["horizon"]), float(c["gamma"]), int(c["repetitions"])
    env = make_env((1, 1), H)
    pfeat = policy_features(env, c["expert"]["policy_rbf"])
    P = pfeat.n_features
    rkind, rn = c["reward_features"]["kind"], c["reward_features"]["n"]
    rfeat = reward_features(env, rkind, rn)
    feats = StateFeatures(rfeat)
    K = feats.n_features
    bins = ActionBins(-env.params.u_max, env.params.u_max, int(c["classifiers"]["bins"]))
    methods = [m for m in METHODS if m in c["methods"]]
    counts = [int(n) for n in c["counts"]]

    # 1. the experts' mean policy
    t0 = time.perf_counter()
    er = c["expert"]["reinforce"]
    log(f"irl_ship: REINFORCE for the experts' mean ({er['iterations']} iterations x {er['n_episodes']} episodes)")
    expert_run = train_reinforce(pfeat, torch.zeros(1, P, dtype=torch.float64), int(er["iterations"]),
                                 int(er["n_episodes"]), float(er["std"]), float(er["eps"]), gamma, H,
                                 env_seed(seed, 1), log=log)
    theta_R = expert_run["theta"][0]
    ref = evaluate(theta_R.unsqueeze(0), pfeat, H, gamma, rfeat)
    walls["expert_reinforce"] = time.perf_counter() - t0
    log(f"irl_ship: theta_R: J = {float(ref['J'][0]):.2f}, {int(ref['length'][0])} steps, gate "
        f"{bool(ref['gate'][0])}")
    var = float(c["expert"]["var"])
    mean, cov = theta_R, var * torch.eye(P, dtype=torch.float64)

    # 2-3. data and reward recovery
    runs, fe_expert, ref_err, timing, memory, status, expert_gate = [], {}, {}, {}, {}, {}, {}
    for m in methods:
        timing[m], memory[m], status[m] = {}, {}, {}
    keep = None
    t0 = time.perf_counter()
    for N in counts:
        theta = expert_params(theta_R, var, (reps * N,), generator(seed, N, 2))
        ev = evaluate(theta, pfeat, H, gamma, rfeat)
        demos, term, Phi = ev["demos"], ev["terminated"], ev["Phi"]
        expert_gate[str(N)] = float(ev["gate"].double().mean())
        sets = _split(demos, term, Phi, reps, N)
        fe_expert[N] = torch.stack([s[2].mean(0) for s in sets])                       # [reps, K]
        ref_err[str(N)] = stats((ref["Phi"][0] - fe_expert[N]).norm(dim=-1))
        if N == counts[-1]:
            keep = sets[0]
        for m in methods:
            ts, ms, st = [], [], []
            for r, (d, tr, _) in enumerate(sets):
                (w, s), dt, mem = _measure(lambda: _recover(m, c, d, tr, d.params, mean, cov, pfeat, feats, bins))
                ts.append(dt)
                ms.append(mem)
                st.append(s)
                runs.append((m, N, r, w))
            timing[m][str(N)] = {"mean_s": sum(ts) / len(ts), "max_s": max(ts), "per_set_s": ts}
            memory[m][str(N)] = {"peak_rss_mib": None if None in ms else max(ms) / 2 ** 20}
            status[m][str(N)] = st
        log(f"irl_ship N={N:<5d} steps/set {int(sets[0][0].lengths.sum()):6d}  " + "  ".join(
            f"{m} {timing[m][str(N)]['mean_s']:.2f}s/{(memory[m][str(N)]['peak_rss_mib'] or float('nan')):.0f}MiB"
            for m in methods))
    walls["data_and_recovery"] = time.perf_counter() - t0

    # 4. imitators: REINFORCE on every recovered reward, batched over runs
    t0 = time.perf_counter()
    im = c["imitator"]
    omega = torch.stack([torch.nan_to_num(w) for *_, w in runs])
    ok = torch.tensor([bool(torch.isfinite(w).all()) for *_, w in runs])
    log(f"irl_ship: REINFORCE imitators for {len(runs)} recovered rewards ({im['iterations']} iterations x "
        f"{im['n_episodes']} episodes)")
    imit = train_reinforce(pfeat, torch.zeros(len(runs), P, dtype=torch.float64), int(im["iterations"]),
                           int(im["n_episodes"]), float(im["std"]), float(im["eps"]), gamma, H, env_seed(seed, 3),
                           linear_reward(rfeat, omega), log=log)
    final = evaluate(imit["theta"], pfeat, H, gamma, rfeat)
    walls["imitators"] = time.perf_counter() - t0
    fe_err = {m: {} for m in methods}
    gate = {m: {} for m in methods}
    true_J = {m: {} for m in methods}
    for m in methods:
        for N in counts:
            idx = [i for i, (mm, nn, _, _) in enumerate(runs) if mm == m and nn == N]
            rr = torch.tensor([runs[i][2] for i in idx])
            e = (final["Phi"][idx] - fe_expert[N][rr]).norm(dim=-1)
            fe_err[m][str(N)] = stats(torch.where(ok[idx], e, torch.nan))
            gate[m][str(N)] = float(final["gate"][idx].double().mean())
            true_J[m][str(N)] = float(final["J"][idx].mean())
    log("irl_ship feature-expectation error at N = " + str(counts[-1]) + ": " + "  ".join(
        f"{m} {fe_err[m][str(counts[-1])]['mean'] or float('nan'):.2f}" for m in methods)
        + f"  (theta_R {ref_err[str(counts[-1])]['mean']:.2f})")

    # 5. RBF reward features at the largest count (Fig. 5.13)
    t0 = time.perf_counter()
    rbf_res, rbf_traj = {}, {}
    rbf_methods = [m for m in _CON if m in c["rbf_variant"]["methods"]]
    if rbf_methods and keep is not None:
        rbf = reward_features(env, "rbf", rn)
        rf2 = StateFeatures(rbf)
        d0, t_0, _ = keep
        Phi_rbf = feature_returns(d0, rf2, gamma)
        ws, sts = [], []
        for m in rbf_methods:
            w, s = _recover(m, c, d0, t_0, d0.params, mean, cov, pfeat, rf2, bins)
            ws.append(w)
            sts.append(s)
        okr = torch.stack([torch.isfinite(w).all() for w in ws])
        imr = train_reinforce(pfeat, torch.zeros(len(ws), P, dtype=torch.float64), int(im["iterations"]),
                              int(im["n_episodes"]), float(im["std"]), float(im["eps"]), gamma, H, env_seed(seed, 4),
                              linear_reward(rbf, torch.stack([torch.nan_to_num(w) for w in ws])))
        fr = evaluate(imr["theta"], pfeat, H, gamma, rbf)
        for i, m in enumerate(rbf_methods):
            e = float((fr["Phi"][i] - Phi_rbf.mean(0)).norm()) if bool(okr[i]) else None
            rbf_res[m] = {"feature_error": e, "status": sts[i], "gate": bool(fr["gate"][i]), "J": float(fr["J"][i])}
            if bool(okr[i]):                 # a failed constraint has no reward to imitate
                rbf_traj[m] = fr["demos"].observation[i][fr["demos"].mask[i]]
    walls["rbf_variant"] = time.perf_counter() - t0

    # figures and summary
    mean_fe = {m: [fe_err[m][str(n)]["mean"] for n in counts] for m in methods}
    figures = {
        "ship_feature_error.png": error_vs_count(fe_err, methods, counts, ref_err,
                                                 "Ship steering (difficult): feature-expectation error (thesis Fig. 5.12)"),
        "ship_cost.png": cost_vs_count(timing, memory, methods, counts),
    }
    if keep is not None:
        d0 = keep[0]
        last = [i for i, (mm, nn, r, _) in enumerate(runs) if nn == counts[-1] and r == 0]
        fd = final["demos"]
        imit_traj = {runs[i][0]: fd.observation[i][fd.mask[i]] for i in last if bool(ok[i])}
        ex = [d0.observation[j][d0.mask[j]] for j in range(min(d0.n_trajectories, 30))]
        figures["ship_trajectories_tiles.png"] = trajectories(
            ex, imit_traj, env, f"Imitators of the recovered rewards, 20x20 tiles, N = {counts[-1]}")
        if rbf_traj:
            figures["ship_trajectories_rbf.png"] = trajectories(
                ex, rbf_traj, env, f"SOME-IRL with 20x20 RBF reward features, N = {counts[-1]} (thesis Fig. 5.13)")
    walls["total"] = time.perf_counter() - t_all
    res = {
        "feature_error": fe_err, "mean_feature_error": mean_fe, "theta_R_feature_error": ref_err,
        "method_time_s": timing, "method_memory": memory, "memory_measure": "peak resident set size above the "
        "RSS at the start of the method's call (Linux VmHWM reset via /proc/self/clear_refs; glibc mmap threshold "
        "fixed at 128 KiB)", "status": status, "imitator_gate_rate": gate, "imitator_true_J": true_J,
        "expert": {"theta_R_J": float(ref["J"][0]), "theta_R_length": int(ref["length"][0]),
                   "theta_R_gate": bool(ref["gate"][0]), "reinforce_curve": expert_run["curve"][:, 0].tolist(),
                   "experts_gate_rate": expert_gate, "n_policy_params": P, "n_reward_features": K},
        "rbf_variant": rbf_res, "phase_wall_s": {k: round(v, 2) for k, v in walls.items()},
        "demonstrations": None,
    }
    save = (keep[0], keep[1]) if bool(c["save_demonstrations"]) and keep is not None else None
    return res, figures, save
