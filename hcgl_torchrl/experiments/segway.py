"""The Segway control graph of thesis Fig. 4.5 (§4.3.2) and its flat black-box baseline.

C_H is a proportional controller on the linear position ``s`` that outputs the angle set-point
``alpha_ref``; phi returns the state without the position, with the angle replaced by its error
w.r.t. the set-point; C_L is a proportional controller on phi's three outputs that gives the wheel
torque.  There are no alarms: both controllers decide at every step and their induced episodes are
the environment's episodes.  C_H is rewarded by the environment reward, C_L by R_L, a quadratic cost
on phi's output with ``M = diag(3, 0.1, 0.1)`` and the fall punishment (-10000).

Both gains are forced positive (``|k|``, as the thesis says), so the error definitions fix which
sign of feedback the controllers can express.  Checked on the environment (the LQR gain of the
linearised system, ``u = -1.80 s + 9.41 alpha + 1.44 d_alpha + 0.22 d_beta``, and closed-loop
rollouts; see docs/segway.md), these conventions make positive gains stabilise:

* ``alpha_ref = |k_H| * s``           (positive u pushes alpha down and the wheel towards s < 0,
  so to bring the Segway from s = -1 to 0 it leans to alpha < 0);
* ``phi = [alpha - alpha_ref, d_alpha, d_beta]``  (error = actual - set-point);
* ``u = |k_1| (alpha - alpha_ref) + |k_2| d_alpha + |k_3| d_beta``.

With ``k_H = 0.19, k_L = (9.4, 1.44, 0.22)`` the Segway balances for the 1500 steps; flipping either
sign makes it leave the field or fall within 100 steps (tests/hcgl_torchrl/experiments/test_segway.py).

The fall punishment is read from the state (a data edge STATE -> R_L): -10000 where the state
reached by the transition is outside the environment's box (``|alpha| > alpha_max``, a fall, or
``|s| > s_max``, out of the field), the same test that ends the episode with -10000 in
:class:`envs.SegwayEnv`.  The out-of-field case is included because every reward is negative: an
episode cut short without a punishment would look better to C_L than a long balanced one.
The reward of a transition is R_L evaluated on the next state (the induced environment reads a
block's reward edge at its next decision, or at the terminal cycle on the last state of an episode).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import nn

from envs import SegwayEnv

from ..blocks import ControlBlock, FunctionBlock
from ..config.fields import coerce, setting
from ..graph import ACTION, REWARD, STATE, ControlGraph

__all__ = ["segway_errors", "segway_low_reward", "position", "GainPolicy", "SegwayFlatPolicy", "SegwayPaddedEnv",
           "ABSORBED_ALPHA",
           "segway_graph", "segway_flat_graph", "hcgl_agent", "flat_agent", "ALGOS", "SegwayHigh", "SegwayLow",
           "SegwayLowReward", "evaluate_first_episodes",
           "evaluate_run_dir", "synchronous_reference", "REFERENCE_AGENTS", "ORIGINAL_CURVES", "plot_curves",
           "best_fixed_gains"]

ALGOS = ("rwr", "reps")
# The angle of the absorbing state of :class:`SegwayPaddedEnv` (unreachable by the dynamics: one
# 0.02 s step from |alpha| <= pi/2 moves alpha by far less than 1 rad).
ABSORBED_ALPHA = 100.0


def position(x: torch.Tensor) -> torch.Tensor:
    """C_H's feature: the linear position ``s`` of the state ``[s, alpha, d_alpha, d_beta]``."""
    return x[..., 0:1]


def segway_errors(state: torch.Tensor, setpoint: torch.Tensor) -> torch.Tensor:
    """phi: ``[alpha - alpha_ref, d_alpha, d_beta]`` from the state ``[s, alpha, d_alpha, d_beta]``
    and the angle set-point ``alpha_ref [..., 1]`` (the position is dropped)."""
    return torch.cat([state[..., 1:2] - setpoint[..., 0:1], state[..., 2:4]], dim=-1)


class LowReward:
    """R_L: ``-e' M e`` on phi's output ``e``, and ``fall_reward`` instead where the state is outside
    the box (``|alpha| > alpha_max`` or ``|s| > s_max``: the environment's fall/out test); 0 in the
    absorbing state of :class:`SegwayPaddedEnv` (``|alpha| >= ABSORBED_ALPHA / 2``), which only
    follows a punished fall."""

    def __init__(self, M=(3.0, 0.1, 0.1), fall_reward: float = -10000.0, alpha_max: float = math.pi / 2,
                 s_max: float = 2.0):
        self.M = tuple(float(m) for m in M)
        if len(self.M) != 3:
            raise ValueError(f"segway low reward: M must have 3 diagonal weights (for phi's 3 outputs), got {M!r}")
        self.fall_reward, self.alpha_max, self.s_max = float(fall_reward), float(alpha_max), float(s_max)

    def __call__(self, e: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        M = torch.tensor(self.M, dtype=e.dtype, device=e.device)
        cost = -(e * e * M).sum(-1, keepdim=True)
        fall = (state[..., 1:2].abs() > self.alpha_max) | (state[..., 0:1].abs() > self.s_max)
        absorbed = state[..., 1:2].abs() >= ABSORBED_ALPHA / 2
        out = torch.where(fall, torch.full_like(cost, self.fall_reward), cost)
        return torch.where(absorbed, torch.zeros_like(out), out)


def segway_low_reward(e: torch.Tensor, state: torch.Tensor, M=(3.0, 0.1, 0.1), fall_reward: float = -10000.0,
                      alpha_max: float = math.pi / 2, s_max: float = 2.0) -> torch.Tensor:
    """Functional form of :class:`LowReward` (``[..., 1]``)."""
    return LowReward(M, fall_reward, alpha_max, s_max)(e, state)


class GainPolicy(nn.Module):
    """The thesis's proportional controller over a vector: ``u = sum_i |k_i| x_i`` (one output).

    :class:`~hcgl_torchrl.policies.ProportionalPolicy` is element-wise (``u_i = |k_i| x_i``); the
    Segway's low level sums the three terms into one torque.  Deterministic, explored at parameter
    level by :class:`~hcgl_torchrl.policies.BlackBoxPolicy` (``act_with(x, theta)``)."""

    def __init__(self, in_dim: int):
        super().__init__()
        self.in_dim, self.out_dim, self.n_params = int(in_dim), 1, int(in_dim)

    def act_with(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        k = theta.to(torch.float64).abs()
        return (k * x.to(torch.float64)).sum(-1, keepdim=True).to(x.dtype)


class SegwayFlatPolicy(nn.Module):
    """The flat baseline's policy: C_H, phi and C_L of Fig. 4.5 composed into one deterministic
    policy of the joint parameters ``theta = [k_H, k_1, k_2, k_3]``::

        u = |k_1| (alpha - |k_H| s) + |k_2| d_alpha + |k_3| d_beta

    (the same functions as the graph's blocks, so the two agents act identically for equal gains)."""

    def __init__(self):
        super().__init__()
        self.in_dim, self.out_dim, self.n_params = 4, 1, 4
        self._high = GainPolicy(1)
        self._low = GainPolicy(3)

    def act_with(self, x: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
        setpoint = self._high.act_with(position(x), theta[..., 0:1])
        return self._low.act_with(segway_errors(x, setpoint), theta[..., 1:4])


class SegwayPaddedEnv(SegwayEnv):
    """:class:`envs.SegwayEnv` whose episodes all last the horizon: synchronous waves of episodes.

    A fall (or leaving the field) gives the -10000 of the transition as in the plain env, but the
    episode does not end there: from the next step on the state is absorbing,
    ``[0, ABSORBED_ALPHA, 0, 0]`` with reward 0, until the horizon, where the episode ends as
    ``terminated`` (``truncated`` if it never fell), or, once every environment of the batch has
    fallen, at the next multiple of ``wave_quantum`` steps, where all end together (``terminated``):
    nothing more can happen in the wave.  With the trainer's ``steps_per_batch`` a divisor of
    ``wave_quantum`` (itself a divisor of the horizon), every wave ends at the end of a collector
    batch, so each learner call sees exactly one wave of complete episodes drawn from one
    distribution.  Every discounted return -- the environment's J,
    C_H's and C_L's (R_L is 0 in the absorbing state) -- equals the plain env's; only the episode
    length is always the horizon, so L must be measured on the plain env
    (:func:`evaluate_run_dir`).

    Why (docs/segway.md): the original ran one environment sequentially, so each C_L update (every
    25 episodes) saw 25 complete episodes of one distribution, whatever their lengths.  The trainer
    restarts every environment as soon as its episode ends and ends a phase when each run has its
    episode quota, dropping the unfinished ones.  On the Segway early episodes fall within ~10 steps
    and good ones last 1500, so the good draws rarely complete before the quota and never reach an
    update: RWR cannot "jump away from the initial parametrization" (thesis §4.3.2).  With every
    episode lasting the horizon, ``E = 25`` environments per run give exactly the original's update
    batches: each wave of 25 episodes is one C_L update, two waves one C_H update, 4 waves a
    training phase, and nothing is cut or evaluated with a length bias.
    """

    def __init__(self, batch_size=(1,), *, wave_quantum: int = 100, **kwargs):
        super().__init__(batch_size, **kwargs)
        q = wave_quantum
        if isinstance(q, bool) or not isinstance(q, int) or q <= 0 or self.horizon % q:
            raise ValueError(f"SegwayPaddedEnv: wave_quantum must be a positive divisor of the horizon "
                             f"({self.horizon}), and the trainer's steps_per_batch a divisor of it; got {q!r}")
        self.wave_quantum = q

    def _dynamics(self, state, action):
        bounds = self._bounds
        stop = (state.abs() > bounds).any(-1, keepdim=True)     # fell before, or already absorbing
        x, r, _ = super()._dynamics(state, action)
        sentinel = torch.zeros_like(x)
        sentinel[..., 1] = ABSORBED_ALPHA
        x = torch.where(stop, sentinel, x)
        r = torch.where(stop, torch.zeros_like(r), r)
        return x, r, torch.zeros_like(stop)

    def _step(self, tensordict):
        out = super()._step(tensordict)
        fallen = (out.get("observation").abs() > self._bounds).any(-1, keepdim=True)
        # the wave ends at the horizon, or once every environment of the batch has fallen, at the next
        # multiple of wave_quantum steps (so that with steps_per_batch dividing it, waves end at batch ends)
        t = out.get("t")
        end = out.get("truncated") | (fallen.all() & (t % self.wave_quantum == 0))
        out.set("terminated", end & fallen)
        out.set("truncated", end & ~fallen)
        out.set("done", end)
        return out


def segway_graph(high_policy, low_policy, high_learner=None, low_learner=None, *, gamma: float = 0.99,
                 low_reward=None) -> ControlGraph:
    """Fig. 4.5 as a :class:`ControlGraph` (not yet compiled).

    ``high_policy``: ``state [.., 4] -> alpha_ref [.., 1]``; ``low_policy``: ``phi [.., 3] -> u [.., 1]``;
    ``low_reward``: R_L's function ``(phi, state) -> [.., 1]`` (default :class:`LowReward`)."""
    g = ControlGraph()
    g.add("C_H", ControlBlock(high_policy, learner=high_learner, gamma=gamma))
    g.add("phi", FunctionBlock(segway_errors, out_dim=3, split_inputs=True))
    g.add("C_L", ControlBlock(low_policy, learner=low_learner, gamma=gamma))
    g.add("R_L", FunctionBlock(low_reward or LowReward(), out_dim=1, split_inputs=True))

    g.data(STATE, "C_H")
    g.data(STATE, "phi").data("C_H", "phi").data("phi", "C_L").data("C_L", ACTION)
    g.reward(REWARD, "C_H")
    g.data("phi", "R_L").data(STATE, "R_L").reward("R_L", "C_L")
    return g


@dataclass
class SegwayHigh:
    """C_H of the Segway HCGL agent (thesis §4.3.2, ``agent.high.*``; the pair group sets ``learner``
    and ``beta`` / ``eps``): ``alpha_ref = |k_H| s``, ``k_H ~ N(mu, sigma^2)`` drawn once per episode."""
    learner: str = setting("rwr", choices=ALGOS, help="RWR (temperature beta) or REPS (KL bound eps)")
    mu: Any = setting(0.0, type=float | list[float], help="initial mean of the gain (a number: every component)")
    sigma: Any = setting(0.02, type=float | list[float], ge=0, help="initial std of the gain (0: no exploration)")
    fit_every: int = setting(50, ge=1, help="update after this many of C_H's episodes (= env episodes) *(orig)*")
    beta: float = setting(1e-2, gt=0, help="RWR: temperature of the exponential reward transformation")
    eps: float = setting(5e-2, gt=0, help="REPS: KL bound of each update")


@dataclass
class SegwayLow(SegwayHigh):
    """C_L of the Segway HCGL agent (thesis §4.3.2, ``agent.low.*``): ``u = |k|' phi``, ``k ~ N(mu,
    sigma^2 I_3)`` drawn once per episode."""
    sigma: Any = setting(2.0, type=float | list[float], ge=0, help="initial std of the gains (0: no exploration)")
    fit_every: int = setting(25, ge=1, help="update after this many episodes")
    beta: float = setting(2e-3, gt=0, help="RWR: temperature of the exponential reward transformation")


@dataclass
class SegwayLowReward:
    """R_L (``agent.low_reward.*``): ``-e'diag(M)e`` on phi's output, ``fall_reward`` instead where
    ``|alpha| > alpha_max`` or ``|s| > s_max`` (the environment's fall/out test on the state reached)."""
    M: list[float] = setting([3.0, 0.1, 0.1], length=3, ge=0, help="diagonal weights on phi's 3 outputs")
    fall_reward: float = setting(-10000.0, help="reward of a fall or of leaving the field")
    alpha_max: float = setting(math.pi / 2, gt=0, help="fall angle (rad)")
    s_max: float = setting(2.0, gt=0, help="half-width of the field (m)")


def _learner(name: str, dist, settings: dict, gamma: float, who: str):
    from ..learners import REPS, RWR

    if name not in ALGOS:
        raise ValueError(f"segway {who}: learner must be one of {ALGOS}, got {name!r}")
    n = settings["fit_every"]
    if name == "rwr":
        return RWR(dist, n_episodes=n, beta=settings["beta"], gamma=gamma)
    return REPS(dist, n_episodes=n, eps=settings["eps"], gamma=gamma)


def _black_box(policy, mu, sigma, runs, seed, unbiased):
    from ..policies import BlackBoxPolicy, DiagonalGaussianDistribution

    P = policy.n_params
    mu = [float(mu)] * P if not isinstance(mu, (list, tuple)) else [float(m) for m in mu]
    sigma = [float(sigma)] * P if not isinstance(sigma, (list, tuple)) else [float(s) for s in sigma]
    dist = DiagonalGaussianDistribution(mu, sigma, n_runs=runs, seed=seed, unbiased=bool(unbiased))
    return BlackBoxPolicy(policy, dist), dist


def hcgl_agent(runs: int = 1, seed: int = 0, *, high: SegwayHigh | dict | None = None,
               low: SegwayLow | dict | None = None, gamma: float = 0.99,
               low_reward: SegwayLowReward | dict | None = None, unbiased: bool = True) -> ControlGraph:
    """The HCGL agent of thesis §4.3.2 on Fig. 4.5 (the original code's settings).

    ``high``: :class:`SegwayHigh` (C_H: ``alpha_ref = |k_H| s``, thesis sigma_high = 0.02, fit every 50
    episodes), ``low``: :class:`SegwayLow` (C_L: ``u = |k|' phi``, sigma_low = 2, fit every 25), either
    as dicts of their fields; both start at the null vector, both discount their episodic returns
    with ``gamma``.  ``low_reward``: :class:`SegwayLowReward`, R_L's settings.
    ``unbiased``: the weighted fit's variance with ``Z = sum w - sum w^2 / sum w`` *(orig,
    MushroomRL)* instead of the maximum-likelihood ``Z = sum w`` (see docs/segway.md).
    The thesis's "high level frozen for the first 2 epochs" is a trainer option
    (``trainer.freeze: {C_H: 2}``), not part of the graph.
    """
    from ..policies import ProportionalPolicy

    h = asdict(coerce(SegwayHigh, high, "agent.high"))
    lo = asdict(coerce(SegwayLow, low, "agent.low"))
    rl = coerce(SegwayLowReward, low_reward, "agent.low_reward")
    high_policy, high_dist = _black_box(ProportionalPolicy(4, 1, n_runs=runs, features=position, n_features=1),
                                        h["mu"], h["sigma"], runs, seed, unbiased)
    low_policy, low_dist = _black_box(GainPolicy(3), lo["mu"], lo["sigma"], runs, seed + 7919, unbiased)
    return segway_graph(high_policy, low_policy,
                        _learner(h["learner"], high_dist, h, gamma, "high"),
                        _learner(lo["learner"], low_dist, lo, gamma, "low"),
                        gamma=gamma, low_reward=LowReward(**asdict(rl)))


def segway_flat_graph(policy, learner=None, *, gamma: float = 0.99) -> ControlGraph:
    """The flat baseline: ``state -> C -> action``, C rewarded by the environment reward."""
    g = ControlGraph()
    g.add("C", ControlBlock(policy, learner=learner, gamma=gamma))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    return g


def flat_agent(runs: int = 1, seed: int = 0, *, learner: str = "rwr", mu=0.0, sigma=2.0, fit_every: int = 25,
               beta: float = 2e-3, eps: float = 5e-2, gamma: float = 0.99, unbiased: bool = True) -> ControlGraph:
    """Flat black-box baseline of §4.3.2: :class:`SegwayFlatPolicy` (the HCGL policy as one
    non-differentiable policy of 4 parameters), ``theta ~ N(mu, sigma^2 I_4)`` per episode (thesis:
    sigma 2, from the null vector), RWR (``beta``) or REPS (``eps``) fit every ``fit_every`` episodes;
    ``unbiased`` as in :func:`hcgl_agent`."""
    policy, dist = _black_box(SegwayFlatPolicy(), mu, sigma, runs, seed, unbiased)
    algo = _learner(learner, dist, {"fit_every": fit_every, "beta": beta, "eps": eps}, gamma, "flat")
    return segway_flat_graph(policy, algo, gamma=gamma)


# ---------------------------------------------------------------------- evaluation without length bias
@torch.no_grad()
def evaluate_first_episodes(agent, env, per_env: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Per run mean J and L ``[R]`` over the first ``per_env`` episodes of *every* environment of
    ``env`` (``[R, E]``), learning off.

    The trainer's evaluation takes each run's first ``eval_episodes`` episodes *to complete*.  On the
    Segway a fall ends an episode within ~10 steps and a balanced one lasts 1500, so while some of a
    run's parameter draws fall, the first completions are almost all falls (an environment that
    falls restarts and falls again before a balanced one is done): J and L are biased towards the
    falls.  Taking the first ``per_env`` episodes of each environment instead gives ``E * per_env``
    independent draws whatever their lengths, as the original's sequential evaluation did.
    """
    agent.train(False)
    agent.reset_induced()
    tenv = agent.wrap_env(env)
    R, E = int(env.batch_size[0]), int(env.batch_size[1])
    g = float(env.gamma)
    ret = torch.zeros(R, E, dtype=torch.float64)
    disc = torch.ones(R, E, dtype=torch.float64)
    ln = torch.zeros(R, E, dtype=torch.float64)
    cnt = torch.zeros(R, E, dtype=torch.long)
    J = torch.zeros(R, E, dtype=torch.float64)
    L = torch.zeros(R, E, dtype=torch.float64)
    td = tenv.reset()
    while int(cnt.min()) < per_env:
        td = agent(td)
        td, td_next = tenv.step_and_maybe_reset(td)
        r = td.get(("next", "reward"))[..., 0].to(torch.float64)
        done = td.get(("next", "done"))[..., 0]
        ret += disc * r
        disc *= g
        ln += 1
        take = done & (cnt < per_env)
        J += torch.where(take, ret, torch.zeros_like(ret))
        L += torch.where(take, ln, torch.zeros_like(ln))
        cnt += done.long()
        ret = torch.where(done, torch.zeros_like(ret), ret)
        disc = torch.where(done, torch.ones_like(disc), disc)
        ln = torch.where(done, torch.zeros_like(ln), ln)
        td = td_next
    n = E * per_env
    return J.sum(-1) / n, L.sum(-1) / n


def evaluate_run_dir(run_dir, epochs=None, envs: int = 100, per_env: int = 1, seed: int = 12345) -> dict:
    """:func:`evaluate_first_episodes` of the agents saved in ``run_dir/checkpoints/epoch_NNNN.pt``
    (all epochs when ``epochs`` is None), on a fresh env with the run's parameters and ``[R, envs]``
    environments; returns ``{epoch: {"J_mean", "J_std", "L_mean", "L_std", "J", "L"}}``."""
    from pathlib import Path

    from ..runtime.evaluate import fresh_env

    ck = Path(run_dir) / "checkpoints"
    files = sorted(ck.glob("epoch_*.pt"))
    out = {}
    for f in files:
        epoch = int(f.stem.split("_")[1])
        if epochs is not None and epoch not in epochs:
            continue
        state = torch.load(f, weights_only=False)
        R = int(state["env"].batch_size[0])
        J, L = evaluate_first_episodes(state["agent"], fresh_env(state["env"], envs, seed + epoch), per_env)
        out[epoch] = {"J_mean": float(J.mean()), "J_std": float(J.std(unbiased=R > 1)), "L_mean": float(L.mean()),
                      "L_std": float(L.std(unbiased=R > 1)), "J": [round(float(v), 2) for v in J],
                      "L": [round(float(v), 1) for v in L]}
    return out


# ---------------------------------------------------------------------- sequential reference (diagnostic)
REFERENCE_AGENTS = ("rwr_rwr", "reps_rwr", "flat_rwr", "flat_reps")


@torch.no_grad()
def synchronous_reference(agent="rwr_rwr", runs: int = 10, epochs: int = 25, seed: int = 0,
                          dtype=torch.float32, env_kwargs: dict | None = None,
                          eval_epochs=(0, 1, 2, 3, 5, 10, 15, 20, 25), log=None) -> dict:
    """The thesis protocol without the graph, in *synchronous waves* (a diagnostic, not the experiment).

    Each run's 25 environments start an episode together with parameters drawn from the current
    distributions and the wave ends when all 25 are over; C_L (or the flat learner) then fits on those
    25 episodes and C_H on every two waves (50 episodes) after its ``freeze`` epochs: exactly the
    batches of the original's one sequential environment, whatever the episode lengths.  Policies,
    rewards, learners and settings are those of :func:`hcgl_agent` / :func:`flat_agent`
    (``agent``: ``rwr_rwr``, ``reps_rwr``, ``flat_rwr`` or ``flat_reps``, or a tuple of them, run
    side by side in one batch with the same seeds as alone), the env is stepped directly
    (``SegwayEnv._dynamics``).  An epoch is 4 training waves (100 episodes); J and L at the epochs in
    ``eval_epochs`` are the means of one extra wave (25 sampled episodes per run).  Returns
    ``{epoch: (J_mean, J_std, L_mean)}`` over runs (for a tuple: ``{agent: that}``), and under
    ``"final"`` the last epoch's per-run J of the distributions' *mean* parameters (one deterministic
    episode), the mean std of each distribution and its mean.  Differs from the graph only in the
    batching of episodes into updates, which is what docs/segway.md uses it to show.
    """
    from ..learners.reps import reps_weights
    from ..policies import DiagonalGaussianDistribution

    names = (agent,) if isinstance(agent, str) else tuple(agent)
    for a in names:
        if a not in REFERENCE_AGENTS:
            raise ValueError(f"synchronous_reference: agent must be one of {REFERENCE_AGENTS} or a tuple of "
                             f"them; got {a!r}")
    A, R, E = len(names), runs, 25
    env = SegwayEnv([A * R * E], dtype=dtype, **(env_kwargs or {}))
    gamma, T = env.gamma, env.horizon
    dists = []
    for a in names:
        if a.startswith("flat"):
            dists.append({"D": DiagonalGaussianDistribution([0.0] * 4, [2.0] * 4, n_runs=R, seed=seed, unbiased=True)})
        else:
            dists.append({"H": DiagonalGaussianDistribution([0.0], [0.02], n_runs=R, seed=seed, unbiased=True),
                          "L": DiagonalGaussianDistribution([0.0] * 3, [2.0] * 3, n_runs=R, seed=seed + 7919,
                                                            unbiased=True)})
    low_r, pol = LowReward(), SegwayFlatPolicy()

    def wave(theta):  # [A, R, n, 4] -> env J, low J, L  [A, R, n]
        n = theta.shape[2]
        th = theta.reshape(-1, 4).to(dtype)
        N = th.shape[0]
        x = env.reset()["observation"][:N]
        alive = torch.ones(N, dtype=torch.bool)
        J, JL, L = (torch.zeros(N, dtype=torch.float64) for _ in range(3))
        g = 1.0
        for _ in range(T):
            x, r, term = env._dynamics(x, pol.act_with(x, th))
            setpoint = th[:, :1].abs() * position(x)
            rl = low_r(segway_errors(x, setpoint), x)[:, 0].double()
            J += torch.where(alive, g * r[:, 0].double(), torch.zeros_like(J))
            JL += torch.where(alive, g * rl, torch.zeros_like(J))
            L += alive.double()
            g *= gamma
            alive &= ~term[:, 0]
            if not bool(alive.any()):
                break
            x = torch.where(alive[:, None], x, torch.zeros_like(x))
        return tuple(v.reshape(A, R, n) for v in (J, JL, L))

    def fit(dist, theta, J, algo, beta, eps=5e-2):
        w = torch.exp(beta * (J - J.max(-1, keepdim=True).values)) if algo == "rwr" else reps_weights(J, eps)[0]
        dist.set_params(dist.mle(theta, w))

    def draw():  # [A, R, E, 4] and the parts
        parts = [(d["D"].sample(E),) if "D" in d else (d["H"].sample(E), d["L"].sample(E)) for d in dists]
        return torch.stack([torch.cat(pp, -1) for pp in parts]), parts

    out = {a: {} for a in names}
    bufs = [[] for _ in names]
    for epoch in range(epochs + 1):
        for _ in range(4 if epoch > 0 else 0):
            theta, parts = draw()
            J, JL, _ = wave(theta)
            for i, (a, d, pp) in enumerate(zip(names, dists, parts)):
                if "D" in d:
                    fit(d["D"], pp[0], J[i], a[5:], 2e-3)
                    continue
                fit(d["L"], pp[1], JL[i], "rwr", 2e-3)
                if epoch > 2:                       # C_H frozen for training epochs 1 and 2
                    bufs[i].append((pp[0], J[i]))
                    if len(bufs[i]) == 2:
                        fit(d["H"], torch.cat([b[0] for b in bufs[i]], 1), torch.cat([b[1] for b in bufs[i]], 1),
                            a.split("_")[0], 1e-2)
                        bufs[i] = []
        if epoch in eval_epochs or epoch == epochs:
            J, _, L = wave(draw()[0])
            for i, a in enumerate(names):
                Jr = J[i].mean(1)
                out[a][epoch] = (float(Jr.mean()), float(Jr.std()), float(L[i].mean()))
                if log is not None:
                    log(f"{a} e{epoch}: J {out[a][epoch][0]:.0f} +- {out[a][epoch][1]:.0f}, L {out[a][epoch][2]:.0f}")
    mean = torch.stack([d["D"].mean() if "D" in d else torch.cat([d["H"].mean(), d["L"].mean()], -1) for d in dists])
    Jm, _, Lm = wave(mean.unsqueeze(2))
    for i, (a, d) in enumerate(zip(names, dists)):
        out[a]["final"] = {"J_at_mean": Jm[i, :, 0].tolist(), "L_at_mean": Lm[i, :, 0].tolist(),
                           "mean": mean[i].tolist(), "std": {k: v.std().mean(-1).tolist() for k, v in d.items()}}
        if log is not None:
            log(f"{a} final: J at the mean parameters {float(Jm[i].mean()):.0f} +- {float(Jm[i].std()):.0f}, "
                f"L {float(Lm[i].mean()):.0f}; mean std {({k: round(sum(v) / len(v), 4) for k, v in out[a]['final']['std'].items()})}")
    return out[names[0]] if isinstance(agent, str) else out


@torch.no_grad()
def best_fixed_gains(env_kwargs: dict | None = None, iters: int = 25, pop: int = 400, elite: int = 40,
                     seed: int = 0) -> tuple[float, list]:
    """The best J found for one deterministic episode of :class:`SegwayFlatPolicy` (the policy class
    of every agent here) by the cross-entropy method from the LQR-like gains ``(0.19, 9.4, 1.44,
    0.216)``: a lower bound of the attainable J of the start state, to judge a learning curve's end
    (docs/segway.md).  ``env_kwargs``: :class:`envs.SegwayEnv` overrides (``dt``, ``start``).
    Returns ``(J, [k_H, k_1, k_2, k_3])``."""
    gen = torch.Generator().manual_seed(seed)
    pol = SegwayFlatPolicy()

    def J_of(th):
        env = SegwayEnv([th.shape[0]], dtype=torch.float64, **(env_kwargs or {}))
        x = env.reset()["observation"]
        J = torch.zeros(th.shape[0], dtype=torch.float64)
        alive = torch.ones(th.shape[0], dtype=torch.bool)
        g = 1.0
        for _ in range(env.horizon):
            x, r, term = env._dynamics(x, pol.act_with(x, th))
            J += torch.where(alive, g * r[:, 0], torch.zeros_like(J))
            g *= env.gamma
            alive &= ~term[:, 0]
            x = torch.where(alive[:, None], x, torch.zeros_like(x))
        return J

    mu = torch.tensor([0.19, 9.4, 1.44, 0.216], dtype=torch.float64)
    sd = mu.abs() * 0.5 + 0.05
    best, arg = -math.inf, mu
    for _ in range(iters):
        th = mu + sd * torch.randn(pop, 4, generator=gen, dtype=torch.float64)
        th[0] = mu
        J = J_of(th)
        if float(J.max()) > best:
            best, arg = float(J.max()), th[J.argmax()].abs()
        top = J.topk(elite).indices
        mu, sd = th[top].mean(0), th[top].std(0) + 1e-3
    return best, arg.tolist()


# Learning curves the original code reached (docs/segway.md, "Results"): mean J at epochs 0/1/5/10/20/25.
ORIGINAL_CURVES = {
    "rwr_rwr": {0: -11246, 1: -3475, 5: -1345, 10: -1081, 20: -1044, 25: -1039},
    "reps_rwr": {0: -11249, 1: -4020, 5: -1466, 10: -1120, 20: -1070, 25: -1067},
    "flat_rwr": {0: -12912, 1: -5386, 5: -1363, 10: -1224, 20: -1198, 25: -1194},
    "flat_reps": {0: -12909, 1: -12772, 5: -11376, 10: -9867, 20: -7699, 25: -7324},
}


def plot_curves(reference: dict, out_prefix, graph_runs: dict | None = None, metric: str = "J", ylim=None,
                suffix: str = "") -> str:
    """Figure of ``metric`` (``J`` or ``L``) per epoch: each agent of ``reference`` (the output of
    :func:`synchronous_reference` for a tuple, or its JSON) as mean +- std over runs, the original
    code's curve (J only, markers) and the ``{label: run dir}`` of ``graph_runs`` (train.py runs:
    mean and 95% band of ``metrics.csv``, or for ``L`` of ``eval_first_episodes.json`` when the run
    dir has one).  ``ylim``: ``(low, high)`` of the axis.  Writes ``<out_prefix>_<metric><suffix>.png``."""
    import json
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..runtime.overlay import read_curve

    if metric not in ("J", "L"):
        raise ValueError(f"plot_curves: metric must be 'J' or 'L', got {metric!r}")
    col = {"J": 0, "L": 2}[metric]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for i, (a, res) in enumerate(reference.items()):
        ep = sorted(int(e) for e in res if e != "final")
        m = [res[e if e in res else str(e)][col] for e in ep]
        c = f"C{i}"
        ax.plot(ep, m, "-o", ms=3, color=c, label=f"{a} (synchronous reference)")
        if metric == "J":
            sd = [res[e if e in res else str(e)][1] for e in ep]
            ax.fill_between(ep, [x - y for x, y in zip(m, sd)], [x + y for x, y in zip(m, sd)], color=c, alpha=0.12)
            o = ORIGINAL_CURVES.get(a)
            if o:
                ax.plot(list(o), list(o.values()), "x--", color=c, lw=0.8, label=f"{a} (original code)")
    for j, (label, d) in enumerate((graph_runs or {}).items()):
        c = f"C{len(reference) + j}"
        ev = Path(d) / "eval_first_episodes.json"
        if metric == "L" and ev.is_file():
            r = json.loads(ev.read_text())
            ep = sorted(int(e) for e in r)
            ax.plot(ep, [r[str(e)]["L_mean"] for e in ep], "-s", ms=3, color=c, label=label)
            continue
        if metric == "L":
            continue
        ep, m, h = read_curve(d, metric)
        ax.plot(ep, m, "-s", ms=3, color=c, label=label)
        ax.fill_between(ep, [x - y for x, y in zip(m, h)], [x + y for x, y in zip(m, h)], color=c, alpha=0.2)
    ax.set_xlabel("epoch")
    ax.set_ylabel({"J": "J (discounted return)", "L": "L (episode length)"}[metric])
    ax.grid(alpha=0.3)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = f"{out_prefix}_{metric}{suffix}.png"
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


if __name__ == "__main__":
    # python -m hcgl_torchrl.experiments.segway <run dir> [epoch ...]   (evaluate_run_dir)
    # python -m hcgl_torchrl.experiments.segway --reference rwr_rwr[,reps_rwr,flat_rwr,flat_reps] [out.json]
    import json
    import sys
    from pathlib import Path

    torch.set_num_threads(1)
    if sys.argv[1] == "--reference":
        res = synchronous_reference(tuple(sys.argv[2].split(",")), log=lambda m: print(m, flush=True))
        if len(sys.argv) > 3:
            Path(sys.argv[3]).write_text(json.dumps(res, indent=1) + "\n")
        raise SystemExit
    run_dir, eps = sys.argv[1], [int(e) for e in sys.argv[2:]] or None
    res = evaluate_run_dir(run_dir, eps)
    (Path(run_dir) / "eval_first_episodes.json").write_text(json.dumps(res, indent=1) + "\n")
    for e, r in res.items():
        print(f"epoch {e}: J {r['J_mean']:.1f} +- {r['J_std']:.1f}, L {r['L_mean']:.1f} +- {r['L_std']:.1f}")
