"""IRL -> HRL (future work in the thesis's conclusions): a reward recovered by SOME-IRL drives a control block.

``python train.py +exp=irl_to_hcgl`` (docs/irl_to_hcgl.md), on the small ship-steering field (Fig. 4.1):

(a) **Demonstrations of a sub-task with a known reward.**  C_L's sub-task (heading error in, rudder
    out; induced episodes of at most 100 steps or until within 0.2 m of the set-point) has the
    hand-written reward ``R_L = cos(heading error)``.  Several suboptimal experts, each a Gaussian
    over C_L's gain ``k`` (SOME-IRL's multiple-expert setting, thesis Ch. 5), steer the ship to
    set-points drawn by a fixed C_H; each expert draws its ``k`` per induced episode.  Their C_L
    episodes are recorded from the graph itself (the block's induced transitions) and saved as a
    checked transitions folder (:mod:`hcgl_torchrl.io.transitions`), one data set per HCGL run.
(b) **SOME-IRL** (:mod:`irl.phase1` MLE of each episode's gain, :mod:`irl.phase2`) recovers
    ``omega`` over Gaussian RBFs of the *next* heading error (C_L is paid at its next decision),
    from the saved folder; ``cos`` is not in the basis.
(c) **HCGL with the recovered reward**: the agent of ``+exp=ship_steering_small`` (same learners and
    settings) with :class:`~hcgl_torchrl.blocks.LinearRewardBlock` on C_L's reward edge in place of
    R_L (:func:`recovered_agent`), each run with the reward of its own data set.
(d) **Evaluation under the true reward**: both agents are ordinary ``train.py`` runs with the same
    seed (same initial policies, env streams); their J per epoch is the env's J, and C_L's mean true
    ``R_L`` per step is measured on their final evaluation episodes.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tensordict import TensorDict

from hcgl_torchrl.config.fields import coerce, setting

__all__ = ["ToHCGLSettings", "check_to_hcgl_config", "expert_graph", "record_demonstrations", "heading_features",
           "recover_rewards", "recovered_agent", "true_low_reward", "run_to_hcgl", "report"]


@dataclass
class ToHCGLSettings:
    """The ``irl`` group of ``+exp=irl_to_hcgl`` (conf/irl/to_hcgl.yaml documents each key)."""
    experiment: str = setting("to_hcgl", choices=("to_hcgl",), help="the runner of irl.experiments")
    expert_means: list[float] = setting([0.15, 0.3, 0.5, 0.75, 1.0], nonempty=True,
                                        help="mean gain k of each expert (one Gaussian over k per expert)")
    expert_std: float = setting(0.05, gt=0, help="std of each expert's gain k, drawn per C_L induced episode")
    demo_envs: int = setting(4, ge=1, help="parallel environments per expert and data set")
    demo_steps: int = setting(1000, ge=1, help="control steps recorded per environment")
    setpoint_mu: list[float] = setting([75.0, 75.0], length=2, help="mean of the fixed C_H's set-points (m)")
    setpoint_sigma: list[float] = setting([40.0, 40.0], length=2, help="std of the fixed C_H's set-points (m)")
    widths: list[float] = setting([0.125, 0.25, 0.5, 1.0], nonempty=True,
                                  help="widths (rad) of the reward features: RBFs of the heading error centred on 0")
    method: str = setting("some_irl", choices=("some_irl", "some_irl_hessian", "some_irl_curvature"),
                          help="SOME-IRL variant of phase 2")
    eps: float = setting(1e-3, gt=0, help="second-order constraint bound of the hessian / curvature variant")
    gamma: float = setting(0.99, gt=0, le=1, help="discount of the feature returns (C_L's PGPE gamma)")
    baseline: str = setting("optimal", choices=("optimal", "component", "none"), help="PGPE baseline")
    constant_tol: float = setting(1e-4, ge=0, help="drop features whose return varies by at most this")
    unseen_tol: float = setting(1e-6, ge=0, help="drop features (nearly) never seen")
    train_true: bool = setting(True, help="also train the agent on the true R_L (the reference)")


def check_to_hcgl_config(c: dict) -> ToHCGLSettings:
    """The checked settings of the ``irl`` group (unknown keys, types and ranges fail by name)."""
    return coerce(ToHCGLSettings, c, "irl")


# ---------------------------------------------------------------------------- (a) demonstrations
class _Recorder:
    """A 'learner' of C_L that keeps its induced transitions (no update)."""

    def __init__(self):
        self.parts = []

    def observe(self, data):
        self.parts.append(data.transitions)


def _heading_error(e: torch.Tensor) -> torch.Tensor:
    return e[..., 0:1]


def expert_graph(means: torch.Tensor, std: float, setpoint_mu, setpoint_sigma, seed: int, recorder=None):
    """Fig. 4.1 with a fixed C_H (set-points ``N(mu, sigma^2)``) and C_L = the experts: run ``r`` is the
    expert ``N(means[r], std^2)`` over ``k`` in ``u = |k| e``, ``k`` drawn per induced episode."""
    from hcgl_torchrl.experiments.ship_steering import FixedSetPoint, ship_steering_graph
    from hcgl_torchrl.policies import BlackBoxPolicy, DiagonalGaussianDistribution, ProportionalPolicy

    R = int(means.numel())
    dist = DiagonalGaussianDistribution(means.reshape(R, 1).to(torch.float64), std, n_runs=R, seed=seed + 1)
    low = BlackBoxPolicy(ProportionalPolicy(2, 1, n_runs=R, features=_heading_error, n_features=1), dist)
    return ship_steering_graph(FixedSetPoint(setpoint_mu, setpoint_sigma, seed=seed), low,
                               low_learner=recorder or _Recorder())


def record_demonstrations(s: ToHCGLSettings, data_sets: int, seed: int) -> TensorDict:
    """C_L's complete induced episodes of every expert, for ``data_sets`` independent data sets, as
    flat transitions: ``observation`` (C_L's input ``[heading error, distance]``), ``action`` (``u``),
    ``("next", "observation")``, ``("next", "done")`` (the episode's last step), ``run`` (the data
    set), ``env`` (the stream), ``t`` (the step in the episode), ``expert`` and ``theta`` (its ``k``).
    One batched rollout of ``data_sets x experts`` runs of ``demo_envs`` environments."""
    from torchrl.collectors import Collector

    from envs import ShipSteeringEnv

    X = len(s.expert_means)
    means = torch.tensor(s.expert_means, dtype=torch.float64).repeat(data_sets)      # run = d * X + expert
    rec = _Recorder()
    env = ShipSteeringEnv([data_sets * X, s.demo_envs], preset="small", seed=seed)
    agent = expert_graph(means, s.expert_std, s.setpoint_mu, s.setpoint_sigma, seed, rec).compile(env=env)
    tenv = agent.wrap_env(env)
    T = 100
    batches = -(-s.demo_steps // T)
    col = Collector(tenv, agent, frames_per_batch=data_sets * X * s.demo_envs * T, total_frames=-1,
                    auto_register_policy_transforms=False, device=tenv.device)
    agent.train(True)
    try:
        for i, batch in enumerate(col):
            agent.learn(batch)
            if i + 1 >= batches:
                break
    finally:
        col.shutdown()
    tr = torch.cat(rec.parts)
    bi = tr["batch_index"]                                      # [M, 2]: (expert run, env)
    run = bi[:, 0]
    flat = TensorDict({
        "observation": tr["state"], "action": tr["action"],
        "next": TensorDict({"observation": tr["next_state"], "done": tr["last"].reshape(-1, 1)}, [tr.numel()]),
        "run": (run // X).reshape(-1, 1), "expert": (run % X).reshape(-1, 1),
        "env": ((run % X) * s.demo_envs + bi[:, 1]).reshape(-1, 1),
        "t": tr["step"].reshape(-1, 1), "theta": tr["policy"]["theta"],
    }, batch_size=[tr.numel()])
    # keep each episode's stored order: streams are rows of the rollout, in time order within a batch
    order = torch.sort(flat["run"][:, 0] * (X * s.demo_envs) + flat["env"][:, 0], stable=True).indices
    return flat[order]


# ---------------------------------------------------------------------------- (b) SOME-IRL
def heading_features(widths):
    """The reward features of C_L's induced transitions: Gaussian RBFs of the *next* heading error,
    all centred on 0, one per width ``sigma_j`` (rad): ``phi_j = exp(-e^2 / (2 sigma_j^2))``
    (:class:`hcgl_torchrl.features.GaussianRBF`, ``scale = 2 sigma^2``).  Every reward on the simplex is
    then some preference for a small heading error; which one (how sharp) is what SOME-IRL recovers.
    ``cos e`` is no member: ``(1 + cos e) / 2 = cos^2(e / 2)`` is only approximated by a mixture."""
    from hcgl_torchrl.features import GaussianRBF
    from irl import StateFeatures

    w = [float(v) for v in widths]
    return StateFeatures(GaussianRBF([[0.0]] * len(w), [[2 * v * v] for v in w], dims=[0], in_dim=2), on="next")


def features_yaml(widths) -> str:
    """The Hydra config of :func:`heading_features` (what ``LinearRewardBlock.from_reward_json`` reads)."""
    w = [float(v) for v in widths]
    return ("# Reward features of +exp=irl_to_hcgl: Gaussian RBFs of C_L's next heading error, centred on 0, widths "
            f"{w} rad.\n_target_: irl.StateFeatures\n\"on\": next\nfeatures:\n"
            "  _target_: hcgl_torchrl.features.GaussianRBF\n"
            f"  centers: {[[0.0]] * len(w)}\n  scale: {[[2 * v * v] for v in w]}\n  dims: [0]\n  in_dim: 2\n")


#: The policy features of C_L (``u = k e``) for ``python -m irl.cli --policy-features``.
POLICY_FEATURES_YAML = ("# C_L's policy features for python -m irl.cli --policy-features: the heading error alone "
                        "(u = k e).\n_target_: hcgl_torchrl.features.PolynomialBasis\nexponents: [[1]]\ndims: [0]\n"
                        "in_dim: 2\n")


def heading_error_feature():
    """C_L's policy feature: the heading error ``e``, the first entry of C_L's input (``u = k e``)."""
    from hcgl_torchrl.features import PolynomialBasis

    return PolynomialBasis([[1]], dims=[0], in_dim=2)


def recover_rewards(demos, features, s: ToHCGLSettings, data_sets: int) -> list[dict]:
    """SOME-IRL on each data set (trajectories of ``run == d``): phase 1 is the MLE of each episode's
    gain ``k`` (``u = k e``, exact for the noiseless experts), the Gaussian fit over all of the data
    set's episodes; phase 2 the configured variant.  Returns ``reward.json`` contents, one per set."""
    from irl.features import feature_returns
    from irl.models import LinearFeatureModel
    from irl.phase1 import fit_gaussian, mle_params
    from irl.phase2 import solve_some_irl, some_irl_terms

    model = LinearFeatureModel(1, features=heading_error_feature())
    con = {"some_irl": "none", "some_irl_hessian": "hessian", "some_irl_curvature": "curvature"}[s.method]
    out = []
    run = demos.extra["run"]
    for d in range(data_sets):                 # one small QP per data set: a loop over problems, not steps
        part = demos.select((run == d).nonzero()[:, 0])
        theta = mle_params(model, part)
        mean, cov = fit_gaussian(theta)
        Phi = feature_returns(part, features, s.gamma)
        M, H = some_irl_terms(theta, Phi, mean, cov, s.baseline, hessian=True)
        est = solve_some_irl(M, H, Phi, con, s.eps if con != "none" else None, s.constant_tol, s.unseen_tol)
        out.append({"data": demos.source, "run": d, "n_trajectories": part.n_trajectories,
                    "n_features": int(Phi.shape[-1]), "method": s.method, "gamma": s.gamma,
                    "phase1": {"phase1": "mle", "policy_params_mean": mean.tolist(),
                               "policy_params_std": cov.diagonal().sqrt().tolist()},
                    "reward": est.as_dict()})
    return out


# ---------------------------------------------------------------------------- (c) the agent
def recovered_agent(runs: int = 1, seed: int = 0, *, reward: str = "", features: str = "", high=None, low=None,
                    gamma: float = 0.99):
    """The HCGL agent of ``+exp=ship_steering_small`` (:func:`~hcgl_torchrl.experiments.ship_steering.hcgl_agent`,
    same learners and settings) with R_L replaced by the reward of ``reward`` (a ``reward.json`` with
    ``omega [K]`` or ``[runs, K]``) over ``features`` (its YAML file): C_L's reward edge reads
    ``phi(C_L's input)' omega``, run ``r`` with its own row."""
    from hcgl_torchrl.blocks import LinearRewardBlock
    from hcgl_torchrl.experiments.ship_steering import hcgl_agent

    block = LinearRewardBlock.from_reward_json(reward, features)
    if block.omega.ndim == 2 and block.omega.shape[0] != runs:
        raise ValueError(f"{reward}: reward.omega holds {block.omega.shape[0]} runs' weights, the agent has "
                         f"runs={runs}; recover one reward per run, or give one omega [K]")
    g = hcgl_agent(runs, seed, high=high, low=low, gamma=gamma)
    g.blocks["R_L"] = block                   # same wiring: phi -> R_L -> reward of C_L
    return g


# ---------------------------------------------------------------------------- (d) true-reward evaluation
def true_low_reward(transitions) -> torch.Tensor:
    """C_L's true reward on a run's saved ``transitions/``: the mean of ``R_L = cos(heading error)``
    over C_L's inputs at every step but the first of each env episode (C_L is paid at its next
    decision), per run ``[R]``."""
    from hcgl_torchrl.io.transitions import load_transitions

    flat = load_transitions(transitions)[:]
    e = flat.get(("hcgl", "C_L", "in"))[:, 0]
    first = flat.get("is_init")[:, 0] if "is_init" in flat.keys() else flat.get("t").reshape(-1) == 0
    run = flat.get("run").reshape(-1)
    keep = ~first
    R = int(run.max()) + 1
    s = torch.zeros(R, dtype=torch.float64).index_add_(0, run[keep], torch.cos(e[keep]).to(torch.float64))
    n = torch.bincount(run[keep], minlength=R).clamp_min(1)
    return s / n


# ---------------------------------------------------------------------------- the experiment
def _per_run_J(run_dir: Path) -> torch.Tensor:
    """``J [epochs + 1, R]`` from a train.py run's ``metrics.csv``."""
    import csv

    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    E, R = max(int(r["epoch"]) for r in rows) + 1, max(int(r["run"]) for r in rows) + 1
    J = torch.full((E, R), float("nan"), dtype=torch.float64)
    for r in rows:
        J[int(r["epoch"]), int(r["run"])] = float(r["J"])
    return J


def _stats(x: torch.Tensor) -> dict:
    return {"mean": round(float(x.mean()), 4), "std": round(float(x.std(unbiased=x.numel() > 1)), 4)}


def _png(fig) -> bytes:
    """The figure as PNG bytes (written atomically by the caller), then closed."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _figures(J: dict, widths, omega: torch.Tensor) -> dict:
    """``irl_to_hcgl_J.png`` (J per epoch, mean +- std over runs, both agents) and
    ``irl_to_hcgl_reward.png`` (the recovered rewards of the runs against the true R_L)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = {}
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, j in J.items():
        m, s = j.mean(1), j.std(1)
        ep = torch.arange(j.shape[0])
        ax.plot(ep, m, marker="o", ms=3, label=label)
        ax.fill_between(ep, m - s, m + s, alpha=0.2)
    ax.set_xlabel("epoch")
    ax.set_ylabel("J (true env reward)")
    ax.set_title(f"ship small, HCGL: true R_L vs recovered reward ({j.shape[1]} runs)")
    ax.legend()
    ax.grid(alpha=0.3)
    out["irl_to_hcgl_J.png"] = _png(fig)
    e = torch.linspace(-math.pi, math.pi, 201, dtype=torch.float64)
    phi = heading_features(widths).features(torch.stack([e, torch.zeros_like(e)], -1))      # [201, K]
    r = phi @ omega.T                                                                       # [201, R]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(e, (1 + torch.cos(e)) / 2, "k", lw=2, label="(1 + cos e) / 2 (true R_L, rescaled)")
    for i in range(r.shape[1]):
        ax.plot(e, r[:, i] / r[:, i].max(), alpha=0.5, label="recovered (each run, max 1)" if i == 0 else None)
    ax.set_xlabel("heading error e (rad)")
    ax.set_ylabel("reward")
    ax.legend()
    ax.grid(alpha=0.3)
    out["irl_to_hcgl_reward.png"] = _png(fig)
    return out


def run_to_hcgl(cfg, run_dir, log=print) -> dict:
    """Steps (a)-(d) of the module docstring into ``run_dir``: ``demonstrations/transitions`` (+ its
    ``summary.json`` with gamma, for ``python -m irl.cli``), ``features.yaml`` and
    ``policy_features.yaml`` (the reward and policy features, as YAML), ``rewards/run_<r>.json``
    and ``reward.json`` (``omega [R, K]``), the two train.py runs ``true/`` and ``recovered/``, the
    figures and ``summary.json``."""
    import time

    from omegaconf import OmegaConf

    from hcgl_torchrl.io.files import atomic_write_bytes, atomic_write_text
    from hcgl_torchrl.io.transitions import write_transitions
    from hcgl_torchrl.train import run as train_run
    from irl import Demonstrations

    from hcgl_torchrl.blocks.reward import load_features

    out = Path(run_dir)
    c = OmegaConf.to_container(cfg.irl, resolve=True)
    s = check_to_hcgl_config(c)
    base = OmegaConf.to_container(cfg, resolve=True)
    base.pop("irl")
    R, seed = int(base["runs"]), int(base["seed"])
    torch.set_num_threads(int(base.get("threads", 1)))
    t0 = time.perf_counter()
    # (a) demonstrations: one data set per HCGL run, saved and read back through the checked loader
    flat = record_demonstrations(s, R, seed + 7)
    folder = write_transitions(out / "demonstrations" / "transitions", flat)
    atomic_write_text(out / "demonstrations" / "summary.json", json.dumps({"gamma": s.gamma}) + "\n")
    demos = Demonstrations.from_buffer(folder)
    log(f"(a) {demos.n_trajectories} C_L episodes of {len(s.expert_means)} experts x {R} data sets -> {folder}")
    # (b) SOME-IRL per data set, features from their YAML file (what the reward block reads)
    atomic_write_text(out / "features.yaml", features_yaml(s.widths))
    atomic_write_text(out / "policy_features.yaml", POLICY_FEATURES_YAML)
    features = load_features(out / "features.yaml")
    rewards = recover_rewards(demos, features, s, R)
    for r in rewards:
        atomic_write_text(out / "rewards" / f"run_{r['run']}.json", json.dumps(r, indent=2) + "\n")
    omega = torch.tensor([r["reward"]["omega"] for r in rewards], dtype=torch.float64)
    atomic_write_text(out / "reward.json", json.dumps({"n_features": int(omega.shape[1]), "method": s.method,
                                                        "reward": {"omega": omega.tolist()}}, indent=2) + "\n")
    t_irl = time.perf_counter() - t0
    log(f"(b) {s.method}: omega per run (widths {s.widths}):\n{omega.numpy().round(3)}")
    # (c) + (d): the two agents, same seed, evaluated by train.py under the env's true reward
    runs = {}
    if s.train_true:
        true_cfg = OmegaConf.create({**base, "name": f"{base['name']}_true"})
        runs["true R_L"] = (train_run(true_cfg, out / "true"), out / "true")
    rec = dict(base, name=f"{base['name']}_recovered")
    rec["agent"] = {**base["agent"], "_target_": f"{__name__}.recovered_agent",
                    "reward": str(out / "reward.json"), "features": str(out / "features.yaml")}
    runs["recovered"] = (train_run(OmegaConf.create(rec), out / "recovered"), out / "recovered")
    J = {k: _per_run_J(d) for k, (_, d) in runs.items()}
    agents = {}
    for k, (summ, d) in runs.items():
        j = J[k]
        agents[k] = {"J_initial": _stats(j[0]), "J_final": _stats(j[-1]), "improvement": _stats(j[-1] - j[0]),
                     "J_final_per_run": [round(float(v), 4) for v in j[-1]],
                     "curve_J_mean": [round(float(v), 4) for v in j.mean(1)],
                     "true_R_L_per_step": _stats(true_low_reward(d / "transitions")) if (d / "transitions").exists()
                     else None, "wall_s": summ["wall_s"], "env_steps": summ["env_steps"]}
    summary = {"name": base["name"], "experiment": "to_hcgl", "seed": seed, "runs": R,
               "epochs": int(base["trainer"]["epochs"]), "irl_wall_s": round(t_irl, 2),
               "n_trajectories": demos.n_trajectories, "omega": omega.tolist(), "agents": agents, "settings": asdict(s)}
    if "true R_L" in J:
        gain_t, gain_r = J["true R_L"][-1] - J["true R_L"][0], J["recovered"][-1] - J["recovered"][0]
        moved = gain_t != 0                    # a ratio only where the true-reward agent improved
        summary["improvement_ratio"] = round(float(gain_r.mean() / gain_t.mean()), 4) if bool(moved.any()) else None
        summary["improvement_ratio_per_run"] = _stats((gain_r / gain_t)[moved]) if bool(moved.any()) else None
    summary["wall_s"] = round(time.perf_counter() - t0, 2)
    for name, png in _figures(J, s.widths, omega).items():
        atomic_write_bytes(out / name, png)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def report(summary: dict) -> str:
    """The table of docs/irl_to_hcgl.md: initial J, final J, improvement per agent, and the ratio."""
    lines = [f"{summary['name']}: {summary['runs']} runs x {summary['epochs']} epochs, seed {summary['seed']}, "
             f"{summary['wall_s']:.0f} s (IRL {summary['irl_wall_s']:.1f} s, {summary['n_trajectories']} C_L episodes)",
             f"  {'agent':<10} {'initial J':>18} {'final J':>18} {'improvement':>18} {'true R_L/step':>16}"]
    for k, a in summary["agents"].items():
        f = lambda d: f"{d['mean']:.2f} +- {d['std']:.2f}"  # noqa: E731
        rl = f"{a['true_R_L_per_step']['mean']:.3f}" if a["true_R_L_per_step"] else "-"
        lines.append(f"  {k:<10} {f(a['J_initial']):>18} {f(a['J_final']):>18} {f(a['improvement']):>18} {rl:>16}")
    if "improvement_ratio" in summary and summary["improvement_ratio"] is None:
        lines.append("  improvement ratio: not defined (the true-reward agent's J did not change; train longer)")
    elif "improvement_ratio" in summary:
        p = summary["improvement_ratio_per_run"]
        lines.append(f"  improvement ratio (recovered / true): {summary['improvement_ratio']:.3f} "
                     f"(per run {p['mean']:.3f} +- {p['std']:.3f})")
    return "\n".join(lines)
