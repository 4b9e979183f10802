"""Expert demonstrations in ``train.py``'s replay-buffer format, for trying :mod:`irl.cli` without a
training run:

    python -m irl.experiments.generate nls --n 500 --out outputs/nls_demos   # -> outputs/nls_demos/transitions
    python -m irl.experiments.generate lqr --dim 2 --n 200 --out outputs/lqr_demos
    python -m irl.experiments.generate ship --n 100 --out outputs/ship_demos  # difficult preset (§5.6.3)

The experts are the thesis's: NLS ``u = theta' x``, ``theta ~ N([6.5178, -2.5994], 0.1 I)``; LQR
``u = theta * x`` (diagonal gains) with ``theta ~ N(Riccati gains of omega*, 1e-3 I)`` (``--action-std``
adds Gaussian action noise).  One trajectory per environment, all steps saved, with what the experts
were beside them: ``experts.json`` (``mean``, ``cov``, each trajectory's ``theta``, for ``irl.cli
--known-distribution``) and ``expert_gain.json`` (``theta = mean``, for ``--expert-gain``).  The
rollouts step all experts at once on plain tensors (:func:`irl.experiments.common.simulate`).  Ship (difficult preset):
``theta ~ N(theta_R, 0.1 I)`` over the 3x3x6x2 RBFs, ``theta_R`` trained by REINFORCE first
(``--iterations``) or read from ``--theta`` (a ``torch.save``d ``[108]`` tensor); the trajectories end at
the gate, out of the field or after ``--horizon`` steps, and are saved by
:func:`irl.experiments.ship_data.save_demonstrations` (with each expert's ``theta``).
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import torch

from .lqr import DEFAULT_OMEGA

__all__ = ["expert_rollouts", "expert_distribution", "main", "DEFAULT_OMEGA", "DEFAULT_SPREAD"]


DEFAULT_SPREAD = {"lqr": 1e-3, "nls": 0.1}


def expert_distribution(env_name: str, dim: int = 2, omega=None, spread: float | None = None):
    """``(mu [P], var)``: the experts' parameters are ``theta_i ~ N(mu, var I)``.  On the LQR ``mu`` is the
    optimal diagonal gain of the reward weights ``omega`` (default :data:`DEFAULT_OMEGA`, length ``dim``,
    on the simplex) under the env's discount, on NLS the thesis's mean; ``var`` is ``spread`` (default
    :data:`DEFAULT_SPREAD`).  Bad values raise a one-line ``ValueError``."""
    var = DEFAULT_SPREAD[env_name] if spread is None else float(spread)
    if not var >= 0:
        raise ValueError(f"expert_rollouts: spread (the experts' parameter variance) must be >= 0, got {spread!r}")
    if env_name == "nls":
        if omega is not None:
            raise ValueError("expert_rollouts: omega sets the LQR experts' reward; the NLS experts have a fixed mean")
        return torch.tensor([6.5178, -2.5994], dtype=torch.float64), var
    from .lqr import expert_gains

    omega = DEFAULT_OMEGA[dim] if omega is None else [float(w) for w in omega]
    if len(omega) != dim or min(omega) < 0 or abs(sum(omega) - 1.0) > 1e-9:
        raise ValueError(f"expert_rollouts: omega must be {dim} non-negative weights summing to 1 (one per "
                         f"LQR state), got {omega}")
    return expert_gains(dim, omega, _env_gamma("lqr", dim)), var


def expert_rollouts(env_name: str, n: int, seed: int = 0, dim: int = 2, action_std: float = 0.0,
                    omega=None, spread: float | None = None, via_env: bool = False):
    """``(td [1, n, T], theta [n, P])``: one rollout per expert, TorchRL's ``env.rollout`` layout, all
    experts stepped at once on plain tensors (:func:`irl.experiments.common.simulate`; ``via_env=True``
    runs ``env.rollout`` itself, which gives the same TensorDict).  The experts' parameters are
    ``theta_i ~ N(mu, spread I)`` (:func:`expert_distribution`), acting deterministically or with
    Gaussian action noise of std ``action_std``."""
    g = torch.Generator().manual_seed(seed)
    mu, var = expert_distribution(env_name, dim, omega, spread)
    theta = mu + math.sqrt(var) * torch.randn(n, mu.numel(), generator=g, dtype=torch.float64)
    if env_name == "nls":
        from envs.nls import NLSEnv

        env = NLSEnv([1, n], dtype=torch.float64, seed=seed + 1)
        act = lambda x: (theta * x).sum(-1, keepdim=True)  # noqa: E731
    else:
        from envs.lqr import LQREnv

        env = LQREnv([1, n], dim=dim, dtype=torch.float64, seed=seed + 1)
        act = lambda x: theta * x  # noqa: E731
    noisy = (lambda x: act(x) + action_std * torch.randn(x.shape[:-1] + act(x).shape[-1:], generator=g,
                                                       dtype=torch.float64)) if action_std > 0 else act
    if via_env:
        from tensordict.nn import TensorDictModule

        with torch.no_grad():
            return env.rollout(env.horizon, policy=TensorDictModule(noisy, in_keys=["observation"],
                                                                    out_keys=["action"])), theta
    return _as_rollout(env, lambda x, t: noisy(x)), theta


def _as_rollout(env, act):
    """:func:`~irl.experiments.common.simulate` over the horizon, stacked into ``env.rollout``'s TensorDict
    ``[*batch, T]`` (``observation``, ``t``, the done flags, ``action`` and their ``next`` values with the
    reward): the format :func:`hcgl_torchrl.io.transitions.save_transitions` writes.  The LQR's
    rewards (deterministic) are computed for all steps at once after the rollout, by its own
    ``_dynamics``; a noisy env's come with each step."""
    from tensordict import TensorDict

    from envs.lqr import LQREnv

    from .common import simulate

    T, B = env.horizon, tuple(env.batch_size)
    later = isinstance(env, LQREnv)
    with torch.no_grad():
        xs, us, x2s, rs = (list(v) for v in zip(*((x, u, x2, r) for _, x, u, x2, r
                                                  in simulate(env, act, T, with_reward=not later))))
    stack = lambda v: torch.stack(v, len(B))  # noqa: E731
    obs, action = stack(xs), stack(us)
    _, reward, term = env._dynamics(obs, action) if later else (None, stack(rs), None)
    term = torch.zeros_like(reward, dtype=torch.bool) if term is None else term
    t = torch.arange(T + 1, dtype=torch.int64).view(*(1,) * len(B), T + 1, 1).expand(*B, T + 1, 1)
    trunc = (t[..., 1:, :] >= T) & ~term
    false = torch.zeros_like(term)
    nxt = {"observation": stack(x2s), "t": t[..., 1:, :].clone(), "reward": reward, "done": term | trunc,
           "terminated": term, "truncated": trunc}
    return TensorDict({"observation": obs, "t": t[..., :-1, :].clone(), "action": action,
                       "done": false, "terminated": false.clone(), "truncated": false.clone(), "next": nxt},
                      batch_size=[*B, T])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m irl.experiments.generate", description=__doc__.split("\n\n")[0])
    p.add_argument("env", choices=("nls", "lqr", "ship"))
    p.add_argument("--n", type=int, default=200, help="number of expert trajectories")
    p.add_argument("--dim", type=int, default=2, choices=(2, 3), help="LQR state dimension")
    p.add_argument("--action-std", type=float, default=0.0)
    p.add_argument("--omega", type=float, nargs="+", default=None,
                   help="lqr: the experts' reward weights omega*, --dim numbers summing to 1 (default 0.3 0.7 / 0.2 0.7 0.1)")
    p.add_argument("--spread", type=float, default=None,
                   help="lqr / nls: variance of the experts' parameters around their mean (default 1e-3 / 0.1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run folder; the buffer goes to <out>/transitions")
    p.add_argument("--horizon", type=int, default=400, help="ship: episode cut")
    p.add_argument("--iterations", type=int, default=80, help="ship: REINFORCE iterations for theta_R")
    p.add_argument("--theta", default=None, help="ship: file with theta_R (skips REINFORCE)")
    a = p.parse_args(argv)
    from ..cli import quiet_torchrl

    quiet_torchrl()
    if a.env == "ship" and (a.omega is not None or a.spread is not None):
        print("error: --omega and --spread set the lqr / nls experts; the ship's are theta_R + N(0, 0.1 I) "
              "(conf/irl/ship.yaml expert.var in the train.py experiment)", file=sys.stderr)
        return 2
    if a.env == "ship":
        return _ship(a)
    from pathlib import Path

    from hcgl_torchrl.io.transitions import save_transitions

    try:
        td, theta = expert_rollouts(a.env, a.n, a.seed, a.dim, a.action_std, a.omega, a.spread)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    path = save_transitions(Path(a.out) / "transitions", [td])
    _summary(a, _env_gamma(a.env, a.dim))
    _experts_files(a, theta)
    print(f"saved {a.n} {a.env} expert trajectories of {td.batch_size[-1]} steps to {path}; their parameter "
          f"distribution to {Path(a.out) / 'experts.json'}, its mean to {Path(a.out) / 'expert_gain.json'}")
    return 0


def _experts_files(a, theta) -> None:
    """What the experts were, in the formats of ``irl.cli``'s known-parameter flags:
    ``<out>/experts.json`` (``--known-distribution``: ``mean [P]``, ``cov = spread I [P, P]`` and each
    trajectory's ``theta [N, P]``, in the buffer's trajectory order) and ``<out>/expert_gain.json``
    (``--expert-gain``: ``theta = mean``, GIRL's expert when the experts do not spread)."""
    from pathlib import Path

    from hcgl_torchrl.io.files import atomic_write_text

    mu, var = expert_distribution(a.env, a.dim, a.omega, a.spread)
    cov = var * torch.eye(mu.numel(), dtype=torch.float64)
    known = {"mean": mu.tolist(), "cov": cov.tolist(), "theta": theta.tolist()}
    atomic_write_text(Path(a.out) / "experts.json", json.dumps(known) + "\n")
    atomic_write_text(Path(a.out) / "expert_gain.json", json.dumps({"theta": mu.tolist()}) + "\n")


def _env_gamma(name: str, dim: int) -> float:
    """The discount of the environment the experts of :func:`expert_rollouts` act in."""
    if name == "nls":
        from envs.nls import NLSParams

        return float(NLSParams().gamma)
    from envs.lqr import LQRParams

    return float(LQRParams(dim=dim).gamma)


def _summary(a, gamma: float) -> None:
    """``<out>/summary.json``: what was generated and its discount (``irl.cli`` reads ``gamma`` from it)."""
    from pathlib import Path

    from hcgl_torchrl.io.files import atomic_write_text

    info = {"name": f"{a.env}_demonstrations", "gamma": gamma, "n_trajectories": a.n, "seed": a.seed}
    atomic_write_text(Path(a.out) / "summary.json", json.dumps(info, indent=1) + "\n")


def _ship(a) -> int:
    from pathlib import Path

    from .common import env_seed, generator
    from .ship_data import expert_demonstrations, save_demonstrations
    from .ship_rl import expert_params, make_env, policy_features, train_reinforce

    if a.n < 1 or a.horizon < 2 or a.iterations < 0:
        print("error: --n >= 1, --horizon >= 2 and --iterations >= 0 are required", file=sys.stderr)
        return 2
    env = make_env((1, 1), a.horizon)
    pf = policy_features(env)
    if a.theta is not None:
        theta_R = torch.as_tensor(torch.load(a.theta), dtype=torch.float64).reshape(-1)
        if theta_R.numel() != pf.n_features:
            print(f"error: --theta {a.theta} holds {theta_R.numel()} numbers, the policy has {pf.n_features}",
                  file=sys.stderr)
            return 2
    else:
        theta_R = train_reinforce(pf, torch.zeros(1, pf.n_features, dtype=torch.float64), a.iterations, 20, 0.05,
                                  0.01, 0.99, a.horizon, env_seed(a.seed, 1), log=print)["theta"][0]
    theta = expert_params(theta_R, 0.1, (a.n,), generator(a.seed, a.n, 2))
    demos, term, _ = expert_demonstrations(theta, pf, a.horizon, 0.99)
    path = save_demonstrations(Path(a.out) / "transitions", demos, term)
    torch.save(theta_R, Path(a.out) / "theta_R.pt")
    _summary(a, 0.99)
    print(f"saved {a.n} ship expert trajectories ({int(demos.lengths.sum())} steps) to {path}; theta_R to "
          f"{Path(a.out) / 'theta_R.pt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
