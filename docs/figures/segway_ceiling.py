"""How good can the Segway's J be?  The ceiling of docs/segway.md ("How good can J be").

    python docs/figures/segway_ceiling.py                      # the thesis env (dt 0.02, start thesis)
    python docs/figures/segway_ceiling.py dt=0.01 start=orig   # the original code's env

Searches the four gains ``theta = [k_H, k_1, k_2, k_3]`` of :class:`SegwayFlatPolicy` (the policy
class of every Segway agent, HCGL and flat: ``u = |k_1| (alpha - |k_H| s) + |k_2| d_alpha +
|k_3| d_beta``) for the best J of one deterministic episode from the start state, with the
cross-entropy method (25 iterations, 400 draws, 40 elite, from the LQR-like gains
``(0.19, 9.4, 1.44, 0.216)``, seed 0).  Every episode is played by ``envs.SegwayEnv`` through its
TorchRL ``step``, all draws of an iteration in one batch.  The best J found is a lower bound of the
attainable J, the bar against which a learning curve's end is judged.  Prints one line:
``J <best> at gains [k_H, k_1, k_2, k_3]``.
"""
from __future__ import annotations

import sys

import torch

from envs import SegwayEnv
from hcgl_torchrl.experiments.segway import SegwayFlatPolicy

START_GAINS = (0.19, 9.4, 1.44, 0.216)


@torch.no_grad()
def episode_returns(theta: torch.Tensor, **env_kwargs) -> torch.Tensor:
    """The discounted return ``[N]`` of one episode per row of ``theta [N, 4]`` (played to its end)."""
    env = SegwayEnv([theta.shape[0]], dtype=torch.float64, **env_kwargs)
    policy = SegwayFlatPolicy()
    td = env.reset()
    J = torch.zeros(theta.shape[0], dtype=torch.float64)
    alive = torch.ones(theta.shape[0], dtype=torch.bool)
    disc = 1.0
    for _ in range(env.horizon):
        td["action"] = policy.act_with(td["observation"], theta)
        nxt = env.step(td)["next"]
        J += torch.where(alive, disc * nxt["reward"][:, 0], torch.zeros_like(J))
        alive &= ~nxt["done"][:, 0]
        if not bool(alive.any()):
            break
        disc *= env.gamma
        td = nxt
    return J


def best_fixed_gains(iters: int = 25, pop: int = 400, elite: int = 40, seed: int = 0,
                     **env_kwargs) -> tuple[float, list[float]]:
    """CEM over the four gains: the best J found and its gains ``|theta|``."""
    gen = torch.Generator().manual_seed(seed)
    mu = torch.tensor(START_GAINS, dtype=torch.float64)
    sd = mu.abs() * 0.5 + 0.05
    best, arg = -float("inf"), mu
    for _ in range(iters):
        theta = mu + sd * torch.randn(pop, 4, generator=gen, dtype=torch.float64)
        theta[0] = mu
        J = episode_returns(theta, **env_kwargs)
        if float(J.max()) > best:
            best, arg = float(J.max()), theta[J.argmax()].abs()
        top = J.topk(elite).indices
        mu, sd = theta[top].mean(0), theta[top].std(0) + 1e-3
    return best, arg.tolist()


def main(argv: list[str]) -> None:
    kwargs = {}
    for a in argv:
        key, sep, value = a.partition("=")
        if not sep or key not in ("dt", "start"):
            raise SystemExit(f"segway_ceiling: arguments are dt=<seconds> and start=thesis|orig|random, got {a!r}")
        kwargs[key] = float(value) if key == "dt" else value
    torch.set_num_threads(1)
    J, gains = best_fixed_gains(**kwargs)
    print(f"J {J:.1f} at gains {[round(g, 3) for g in gains]}")


if __name__ == "__main__":
    main(sys.argv[1:])
