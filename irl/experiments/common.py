"""Shared pieces of the IRL experiments: seeded generators, batched rollouts that stream the reward
features, retry of an infeasible constraint, and per-count statistics."""
from __future__ import annotations

import time

import torch

from ..errors import IRLSolverError

__all__ = ["generator", "env_seed", "rollout", "simulate", "solve_or_relax", "stats", "Timer"]


def generator(seed: int, *tags: int) -> torch.Generator:
    """A ``torch.Generator`` seeded from ``seed`` and integer tags (stable across processes)."""
    h = int(seed) & 0xFFFFFFFF
    for t in tags:
        h = (h * 1_000_003 + int(t) + 0x9E3779B9) % (1 << 61)
    return torch.Generator().manual_seed(h)


def env_seed(seed: int, *tags: int) -> int:
    return int(torch.randint(0, 2 ** 62, (), generator=generator(seed, *tags)))


def _transition(env, with_reward: bool):
    """``(x, u) -> (x_next, reward or None)`` of ``env``: the environment's own transition function
    (``BatchedEnv._dynamics``, what ``env.step`` computes); on the LQR without the reward, only its
    linear map ``x' = A x + B u`` (the same expression as its ``_dynamics``, so the same numbers: the
    reward's two quadratic forms cost more than the step itself)."""
    from envs.lqr import LQREnv

    if isinstance(env, LQREnv) and not with_reward and env.device.type == "cpu":
        # numpy's matmul of [R, N, d] by a d x d matrix is several times cheaper than torch's at these sizes
        # (the tensors share memory; no copy)
        A_T, B_T = env.A.T.numpy(), env.B.T.numpy()
        return lambda x, u: (torch.from_numpy(x.numpy() @ A_T + u.numpy() @ B_T), None)

    def step(x, u):
        x2, r, _ = env._dynamics(x, u)
        return x2, r

    return step


def simulate(env, act, steps: int, via_env: bool = False, with_reward: bool = False):
    """Yield ``(t, x, u, x_next, reward)`` for ``steps`` steps of ``env`` (batch ``[R, N]``, every run and
    expert at once) under ``u = act(x, t)``; ``reward`` is ``None`` unless ``with_reward``.

    The steps apply the environment's transition function (:func:`_transition`) to plain tensors: one
    ``env.reset()`` for the start states, then no TensorDict, spec check or ``step_mdp`` per step, which
    is what made the expert data cost more than the IRL that reads them.  The random draws are the
    same, in the same order (start states and dynamics noise from the env's generator, actions from
    ``act``), so the numbers equal those of ``env.step`` (``via_env=True``, the TorchRL step path, kept
    for the tests that compare the two).  The rollout runs through ``done`` as ``env.step`` does (the
    LQR and NLS never terminate; a step past the horizon is only flagged ``truncated``).  Iterate it under
    ``torch.no_grad()`` (as :func:`rollout` does; a generator decorated with it would re-enter the
    context at every step)."""
    td = env.reset()
    x = td["observation"]
    state_t = td["t"]
    step = None if via_env else _transition(env, with_reward)
    for t in range(steps):
        u = act(x, t)
        if u.dtype != x.dtype:
            u = u.to(x.dtype)
        if via_env:
            from torchrl.envs.utils import step_mdp

            td["action"] = u
            td = env.step(td)
            x2 = td["next", "observation"]
            yield t, x, u, x2, td["next", "reward"]
            td = step_mdp(td)
            x = td["observation"]
            continue
        if t == 0:
            env._check_action(u)
        if env.check_finite:
            env._check_finite_action(u, state_t + t)
        x2, r = step(x, u)
        yield t, x, u, x2, r
        x = x2


@torch.no_grad()
def rollout(env, act, steps: int, features=None, gamma: float = 1.0, keep: bool = True, on_step=None,
            via_env: bool = False):
    """Run ``env`` (batch ``[R, N]``) for ``steps`` steps with ``u = act(x, t)`` (:func:`simulate`).

    Returns ``(demos, Phi)``: the trajectories as :class:`~irl.data.Demonstrations` ``[R, N, T]`` (if
    ``keep``) and, with ``features``, their discounted feature returns ``[R, N, K]`` accumulated step
    by step (the per-step features are never stored).  ``on_step(t, x, u, x_next, phi_t)`` sees every
    step (GIRL's streaming GPOMDP)."""
    rec, Phi = ([], [], []), None
    for t, x, u, x2, _ in simulate(env, act, steps, via_env):
        phi = None
        if features is not None:
            phi = features(x, u, x2)
            if phi.dtype != torch.float64:
                phi = phi.to(torch.float64)
            Phi = gamma ** t * phi if Phi is None else Phi + gamma ** t * phi
        if on_step is not None:
            on_step(t, x, u, x2, phi)
        if keep:
            for lst, v in zip(rec, (x, u, x2)):
                lst.append(v)
    if not keep:
        return None, Phi
    from ..data import Demonstrations

    return Demonstrations(*(torch.stack(v, -2) for v in rec), source="generated rollouts"), Phi


def solve_or_relax(solve, eps: float, on_infeasible: str, relax_fraction: float):
    """``solve(eps)`` (constraint ``value <= -eps``); if it is infeasible and ``on_infeasible == "relax"``,
    retry once with the bound ``ref + relax_fraction * (best - ref)``: ``best`` is the lowest value
    reachable on the simplex and ``ref`` the weakest bound that still means something -- 0 (a maximum)
    when ``best < 0``, else the value at the unconstrained optimum (``IRLSolverError.reference``; a
    departure from the thesis, docs/irl_ship.md: no reward makes the estimated Hessian negative
    definite, so the retry asks for the reward as far towards it as ``relax_fraction`` says).  Returns
    ``(estimate or None, eps_used or None, status)`` with status ``ok`` / ``relaxed`` / ``failed``."""
    try:
        return solve(eps), eps, "ok"
    except IRLSolverError as err:
        if on_infeasible == "raise":
            raise
        best, ref = err.best, (0.0 if err.best is not None and err.best < 0 else err.reference)
        if on_infeasible == "relax" and best is not None and ref is not None and ref > best:
            e2 = -(ref + relax_fraction * (best - ref))
            try:
                return solve(e2), e2, "relaxed"
            except IRLSolverError:
                pass
        return None, None, "failed"


def stats(values) -> dict:
    """Mean, std, median, quartiles and the number of finite entries of a list/tensor of errors."""
    v = torch.as_tensor(values, dtype=torch.float64).reshape(-1)
    ok = v[torch.isfinite(v)]
    n = int(ok.numel())
    if n == 0:
        return {"mean": None, "std": None, "median": None, "q25": None, "q75": None, "n": 0,
                "failed": int(v.numel())}
    q = torch.quantile(ok, torch.tensor([0.25, 0.5, 0.75], dtype=torch.float64))
    return {"mean": float(ok.mean()), "std": float(ok.std()) if n > 1 else 0.0, "median": float(q[1]),
            "q25": float(q[0]), "q75": float(q[2]), "n": n, "failed": int(v.numel() - n)}


class Timer:
    """Accumulates wall time per name: ``with timer("some_irl"): ...``."""

    def __init__(self):
        self.total: dict = {}

    def __call__(self, name: str):
        timer = self

        class _Ctx:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                timer.total[name] = timer.total.get(name, 0.0) + time.perf_counter() - self.t0

        return _Ctx()

    def rounded(self) -> dict:
        return {k: round(v, 3) for k, v in self.total.items()}
