"""Ghavamzadeh & Mahadevan's hierarchical agent on the big ship-steering field, as the control graph
of thesis Fig. 4.3 (§4.3.1 "Big environment"; the original code's settings on the big field).

Blocks (thesis names in brackets)::

    phi      20x20 tiling of (x, y) over [0, 1000]^2 -> tile index            [phi]
    C_H      Watkins Q(lambda) over the 400 tiles, epsilon-greedy, 8 directions [C_H]
    S        direction -> subtask: 0 straight (even d), 1 diagonal (odd d)   [S]
    H        hold: the environment state at C_H's decision (subtask start)   [H]
    Gamma    roto-translation of the state into the subtask frame            [Gamma]
    sel      selector over the chains [C_plus] (straight) and [C_cross] (diagonal)
    C_plus   GPOMDP, Gaussian linear in 5x5x10 tiles (3 tilings) of (x', y', theta')  [C_+]
    C_cross  the same for the diagonal subtask                              [C_x]
    R_L      low-level reward on Gamma's output                             [R_L]
    R_H      100 when the environment episode ends through the gate        [R_H]
    R_plus   sum of the environment rewards over the low-level episode     [R_+]
    R_high   R_H + R_plus, C_H's reward                                    (the thesis's sum node)

Directions: ``d = 0..7`` points at the world angle ``d * pi / 4`` from the ``+x`` axis,
counter-clockwise (0 east, 1 north-east, 2 north, ..., 7 south-east).  Straight subtasks (even ``d``)
are rotated into the "right" subtask (start ``(40, 75)``, goal ``(140, 75)``), diagonal ones (odd
``d``) into the "up-right" subtask (start ``(40, 40)``, goal ``(140, 140)``); both rotations are the
multiple of 90 degrees ``beta = floor(d / 2) * pi / 2``, so the map is exact (no rounding)::

    x' = c_x + cos(beta) (x - x0) + sin(beta) (y - y0)
    y' = c_y - sin(beta) (x - x0) + cos(beta) (y - y0)
    theta' = wrap(theta + beta),   omega' = omega

with ``(x0, y0)`` the held start.  ``theta`` is measured from the ``y`` axis towards ``x`` (the
environment moves by ``(v sin theta, v cos theta)``, Appendix A.3), i.e. clockwise, so rotating the
frame by ``-beta`` adds ``beta`` to the heading; a rotation keeps the turning rate.

Where the thesis text leaves things open, what we chose (*interpretation*):

* The numbering of the 8 directions is ours (the thesis does not give it); it only permutes C_H's
  actions.
* R_L = ``exp(-dtheta^2 / (pi/6)^2) - 1`` on every step, *plus* -100 where the subtask state is out
  of ``[0, 150]^2`` or *plus* +100 where it is within 10 m of the goal (out takes precedence); the
  thesis: "gives -100 ..., +100 ..., plus the following penalty for each step".  ``dtheta`` is the
  heading error towards the subtask goal (:func:`~.ship_steering.ship_errors`).  The low-level
  episode ends (absorbing) at the same two events.
* C_H's Q(lambda) target uses the fixed per-decision discount 0.99 (``target="mdp"``), as the
  original code's MDP view of each level (the prey-predator experiment's 0.99^10 is the same
  convention); ``high.target: smdp`` gives ``0.99^N``.  Its reward is the undiscounted sum R_plus
  plus the gate bonus R_H.
* Epsilon: 0.1 for the first ``4 x 800`` of C_H's training episodes (= environment episodes; C_H
  has no local termination), then divided by 1.01 every 50 (:class:`~hcgl_torchrl.value.StepDecay`);
  evaluation episodes do not advance it, and evaluation uses the current epsilon (as the original's
  evaluation, which draws actions with the agents' policies).  Ties between equal Q values go to
  the lowest direction (Q starts at 0; rewards are negative, so tried directions fall below untried
  ones).
* C_plus / C_cross: diagonal Gaussian, mean linear in the tiles, *learned* std starting at 0.03
  ("initial standard deviation"), GPOMDP fit every 50 induced episodes *(orig)*, gamma 0.99.
  Departure: the step is the norm-bounded one of §3.9.1 with ``eps = 0.08`` (``low.step:
  adaptive``, the default) rather than the thesis's "learning rate fixed at 0.08" (``low.step:
  fixed``).  With the fixed rate the first GPOMDP gradients are large (scores ``~1/sigma = 33`` per
  step times returns of +-100, summed over the episode), so the first updates move the parameters
  and the std by orders of magnitude more than the std's 0.03: a random bang-bang rudder that no
  longer learns.  The adaptive step bounds each move at ``||delta|| = sqrt(0.08) = 0.28`` (both
  rules on the straight subtask alone: docs/ship_steering_big.md, "Where we depart").  The tiles
  are ``Tiles.generate(3, [5, 5, 10])`` over ``[0, 150]^2 x [-pi, pi]``; the subtask state may leave
  the box on the last step, where the tiles clamp.
* Departure: a safety horizon ``low.horizon`` (default 300 steps) on the low-level episode, which
  in the thesis ends only at the goal or on leaving the square; a policy that circles inside the
  square would otherwise keep C_H from deciding for up to the environment's 5000 steps, and the
  GPOMDP batch grows with the longest episode.  A direct crossing is far shorter: the goals lie
  100 m and 141 m from the starts, about 56 and 79 control steps at 1.8 m per step (3 sub-steps of
  ``v dt = 0.6`` m).
* As the thesis notes, the local controllers' absorbing states are not real absorbing states of
  the environment: the block still outputs an action there.
"""
from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import torch

from ..blocks import ControlBlock, FunctionBlock, HoldBlock, RewardAccumulator, SelectorBlock
from ..config.fields import coerce, setting
from ..graph import ACTION, REWARD, STATE, ControlGraph
from .ship_steering import ship_errors

__all__ = ["N_DIRECTIONS", "STRAIGHT", "DIAGONAL", "SUBTASK_START", "SUBTASK_GOAL", "SUBTASK_SIZE",
           "subtask_of", "rototranslate", "subtask_out", "subtask_reached", "low_reward", "gate_bonus",
           "ghavamzadeh_graph", "ghavamzadeh_agent", "GhavamzadehHigh", "GhavamzadehLow"]

N_DIRECTIONS = 8
STRAIGHT, DIAGONAL = 0, 1
SUBTASK_START = ((40.0, 75.0), (40.0, 40.0))
"""Where the subtask frame puts the start of a straight / diagonal subtask."""
SUBTASK_GOAL = ((140.0, 75.0), (140.0, 140.0))
"""Goal of the straight / diagonal subtask in its frame."""
SUBTASK_SIZE = 150.0
"""The subtask region is ``[0, SUBTASK_SIZE]^2`` in its frame."""
GOAL_RADIUS = 10.0
"""The subtask goal is reached within this distance (m)."""
HEADING_SCALE = math.pi / 6
"""r_extra = exp(-dtheta^2 / HEADING_SCALE^2) - 1."""

# cos / sin of beta = k pi / 2, k = floor(d / 2) = 0..3: exact table, no rounding
_COS = (1.0, 0.0, -1.0, 0.0)
_SIN = (0.0, 1.0, 0.0, -1.0)


def _direction_index(direction: torch.Tensor, who: str) -> torch.Tensor:
    d = (direction.round() if direction.is_floating_point() else direction).long()
    if d.numel() and (int(d.min()) < 0 or int(d.max()) >= N_DIRECTIONS):
        raise ValueError(f"{who}: directions must lie in 0..{N_DIRECTIONS - 1}, got {int(d.min())}..{int(d.max())}")
    return d


def subtask_of(direction: torch.Tensor) -> torch.Tensor:
    """S: direction ``[..., 1]`` -> subtask ``[..., 1]`` (0 straight for even ``d``, 1 diagonal for odd),
    as a float (the selector's index input)."""
    d = _direction_index(direction, "subtask_of")
    return torch.remainder(d, 2).to(direction.dtype if direction.is_floating_point() else torch.float64)


def rototranslate(state: torch.Tensor, start: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """Gamma: the ship state ``[x, y, theta, omega]`` ``[..., 4]`` in the frame of the subtask that
    began at ``start`` (``[..., >= 2]``, its first two entries the start position) in ``direction``
    ``[..., 1]`` (0..7); see the module docstring for the formula."""
    d = _direction_index(direction, "rototranslate")[..., 0]
    k = torch.div(d, 2, rounding_mode="floor")
    sub = torch.remainder(d, 2)
    dt = state.dtype
    cos = torch.tensor(_COS, dtype=dt, device=state.device)[k]
    sin = torch.tensor(_SIN, dtype=dt, device=state.device)[k]
    c = torch.tensor(SUBTASK_START, dtype=dt, device=state.device)[sub]          # [..., 2]
    dx = state[..., 0] - start[..., 0]
    dy = state[..., 1] - start[..., 1]
    x = c[..., 0] + cos * dx + sin * dy
    y = c[..., 1] - sin * dx + cos * dy
    beta = k.to(dt) * (math.pi / 2)
    th = torch.remainder(state[..., 2] + beta + math.pi, 2 * math.pi) - math.pi
    return torch.stack([x, y, th, state[..., 3]], dim=-1)


def subtask_out(sub_state: torch.Tensor, size: float = SUBTASK_SIZE) -> torch.Tensor:
    """``[..., 1]`` bool: the subtask position is outside ``[0, size]^2``."""
    p = sub_state[..., 0:2]
    return ((p < 0) | (p > size)).any(-1, keepdim=True)


def _goal(subtask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    s = (subtask.round() if subtask.is_floating_point() else subtask).long()[..., 0].clamp(0, 1)
    return torch.tensor(SUBTASK_GOAL, dtype=like.dtype, device=like.device)[s]


def subtask_reached(sub_state: torch.Tensor, subtask: torch.Tensor, radius: float = GOAL_RADIUS) -> torch.Tensor:
    """``[..., 1]`` bool: within ``radius`` of the goal of ``subtask`` (0 straight, 1 diagonal)."""
    g = _goal(subtask, sub_state)
    return (sub_state[..., 0:2] - g).norm(dim=-1, keepdim=True) < radius


def low_reward(sub_state: torch.Tensor, subtask: torch.Tensor) -> torch.Tensor:
    """R_L ``[..., 1]``: ``exp(-dtheta^2/(pi/6)^2) - 1``, plus -100 when out of the subtask square,
    else plus +100 within 10 m of the subtask's goal (module docstring)."""
    g = _goal(subtask, sub_state)
    dtheta = ship_errors(sub_state, g)[..., 0:1]
    r = torch.exp(-(dtheta / HEADING_SCALE) ** 2) - 1
    out = subtask_out(sub_state)
    reached = subtask_reached(sub_state, subtask) & ~out
    return r + torch.where(out, -100.0, torch.where(reached, 100.0, 0.0)).to(r.dtype)


def _absorbing(subtask: int):
    def absorbing(sub_state):
        s = torch.full_like(sub_state[..., :1], float(subtask))
        return subtask_out(sub_state) | subtask_reached(sub_state, s)
    absorbing.__name__ = f"subtask_{'straight' if subtask == STRAIGHT else 'diagonal'}_end"
    return absorbing


def gate_bonus(reward: torch.Tensor, bonus: float = 100.0) -> torch.Tensor:
    """R_H: ``bonus`` where the environment reward is the gate's 0 (the only 0 reward of the big
    field: a step gives -1 and leaving the field -100), else 0.  C_H reads it only at its next
    decision or at an episode's terminal cycle, where 0 means the gate was crossed."""
    return torch.where(reward == 0, bonus, 0.0).to(reward.dtype)


def _add(a, b):
    return a + b


class TileIndex(torch.nn.Module):
    """phi: the index of the active tile of a ``n x n`` grid over ``[low, high]^2`` of ``(x, y)``
    (columns 0, 1 of the state), as a float ``[..., 1]``; C_H's Q-function one-hot encodes it."""

    def __init__(self, n_tiles: int = 20, low: float = 0.0, high: float = 1000.0, in_dim: int = 4):
        super().__init__()
        from ..features import Tiles

        self.tiles = Tiles([low, low], [high, high], [n_tiles, n_tiles], dims=[0, 1], in_dim=in_dim, output="index")
        self.n_features, self.in_dim, self.out_dim = self.tiles.n_features, in_dim, 1

    def forward(self, x):
        return self.tiles(x).to(x.dtype)


class OneHot(torch.nn.Module):
    def __init__(self, n: int):
        super().__init__()
        self.n = int(n)

    def forward(self, idx):
        return torch.nn.functional.one_hot(idx[..., 0].round().long(), self.n).to(idx.dtype)


def ghavamzadeh_graph(high_policy, straight_policy, diagonal_policy, high_learner=None, straight_learner=None,
                      diagonal_learner=None, *, n_tiles: int = 20, low_horizon: int | None = 300,
                      low_gamma: float = 0.99, gate_reward: float = 100.0) -> ControlGraph:
    """Fig. 4.3 as a :class:`ControlGraph` (not yet compiled); see the module docstring."""
    g = ControlGraph()
    g.add("phi", FunctionBlock(TileIndex(n_tiles), out_dim=1))
    g.add("C_H", ControlBlock(high_policy, learner=high_learner, gamma=1.0))
    g.add("S", FunctionBlock(subtask_of, out_dim=1))
    g.add("H", HoldBlock())
    g.add("Gamma", FunctionBlock(rototranslate, out_dim=4, split_inputs=True))
    g.add("C_plus", ControlBlock(straight_policy, learner=straight_learner, horizon=low_horizon,
                                 absorbing=_absorbing(STRAIGHT), gamma=low_gamma))
    g.add("C_cross", ControlBlock(diagonal_policy, learner=diagonal_learner, horizon=low_horizon,
                                  absorbing=_absorbing(DIAGONAL), gamma=low_gamma))
    g.add("sel", SelectorBlock([["C_plus"], ["C_cross"]]))
    g.add("R_L", FunctionBlock(low_reward, out_dim=1, split_inputs=True))
    g.add("R_H", FunctionBlock(functools.partial(gate_bonus, bonus=gate_reward), out_dim=1))
    g.add("R_plus", RewardAccumulator("sum"))
    g.add("R_high", FunctionBlock(_add, out_dim=1, split_inputs=True))

    g.data(STATE, "phi").data("phi", "C_H").data("C_H", "S")
    g.data(STATE, "H")
    g.data(STATE, "Gamma").data("H", "Gamma").data("C_H", "Gamma")
    g.data("S", "sel").data("Gamma", "sel").data("sel", ACTION)
    g.data("Gamma", "R_L").data("S", "R_L").reward("R_L", "C_plus").reward("R_L", "C_cross")
    g.data(REWARD, "R_H").data(REWARD, "R_plus")
    g.data("R_H", "R_high").data("R_plus", "R_high").reward("R_high", "C_H")
    for low in ("C_plus", "C_cross"):
        g.alarm(low, "C_H").alarm(low, "H").alarm(low, "R_plus")
    return g


@dataclass
class GhavamzadehHigh:
    """C_H (thesis §4.3.1; lr 0.08 *(orig)*, ``agent.high.*``): Q(lambda) on an ``n_tiles x n_tiles``
    grid over the field, epsilon-greedy over the 8 directions."""
    n_tiles: int = setting(20, ge=1, help="phi: n_tiles x n_tiles grid over the 1000 m field")
    gamma: float = setting(0.99, gt=0, le=1, help="Q(lambda)'s discount")
    lam: float = setting(0.9, ge=0, le=1, help="trace decay lambda")
    lr: float = setting(0.08, gt=0, help="Q(lambda)'s learning rate")
    traces: str = setting("accumulating", choices=("accumulating", "replacing"), help="eligibility traces")
    target: str = setting("mdp", choices=("mdp", "smdp"),
                          help="mdp: fixed per-decision discount gamma (the original's view of each level); "
                               "smdp: gamma^N")
    epsilon: float = setting(0.1, ge=0, le=1, help="epsilon-greedy: epsilon for the first epsilon_delay training "
                                                  "episodes (4 epochs x 800) ...")
    epsilon_delay: int = setting(3200, ge=0, help="... then ...")
    epsilon_factor: float = setting(1.01, ge=1, help="... divided by epsilon_factor ...")
    epsilon_every: int = setting(50, ge=1, help="... every epsilon_every episodes")
    gate_reward: float = setting(100.0, help="R_H: reward for crossing the gate")


@dataclass
class GhavamzadehLow:
    """C_plus / C_cross (thesis §4.3.1; 3 tilings and fit every 50 *(orig)*, ``agent.low.*``): diagonal
    Gaussian, mean linear in ``Tiles.generate(n_tilings, n_tiles)`` over (x', y', theta') in
    ``[0,150]^2 x [-pi, pi]``; learned std starting at sigma; GPOMDP."""
    sigma: float = setting(0.03, gt=0, help="initial std")
    lr: float = setting(0.08, gt=0, help="GPOMDP: the norm-bounded step eps (step: adaptive) or the learning rate "
                                        "(step: fixed)")
    step: str = setting("adaptive", choices=("adaptive", "fixed"),
                        help="adaptive (our default) or the thesis's fixed rate, with which the std blows up "
                             "(module docstring)")
    fit_every: int = setting(50, ge=1, help="update after this many induced episodes *(orig)*")
    gamma: float = setting(0.99, gt=0, le=1, help="discount of the induced episodes")
    n_tilings: int = setting(3, ge=1, help="tilings of the subtask state")
    n_tiles: list[int] = setting([5, 5, 10], ge=1, length=3, help="tiles per axis of (x', y', theta')")
    horizon: int | None = setting(300, ge=1,
                                  help="safety bound on a subtask episode (steps; null: none, as the thesis)")


def _low_level(runs: int, seed: int, lo: dict):
    from ..features import Tiles
    from ..learners import GPOMDP, AdaptiveStep, FixedStep
    from ..policies import DiagonalGaussianPolicy

    tiles = Tiles.generate(int(lo["n_tilings"]), list(lo["n_tiles"]), [0.0, 0.0, -math.pi],
                           [SUBTASK_SIZE, SUBTASK_SIZE, math.pi], dims=[0, 1, 2], in_dim=4)
    policy = DiagonalGaussianPolicy(4, 1, std=lo["sigma"], n_runs=runs, features=tiles,
                                    n_features=tiles.n_features, seed=seed)
    step = FixedStep(lo["lr"]) if lo["step"] == "fixed" else AdaptiveStep(lo["lr"])
    learner = GPOMDP(policy, n_episodes=int(lo["fit_every"]), step=step, gamma=float(lo["gamma"]))
    return policy, learner


def ghavamzadeh_agent(runs: int = 1, seed: int = 0, *, n_envs: int = 1, high: GhavamzadehHigh | dict | None = None,
                      low: GhavamzadehLow | dict | None = None) -> ControlGraph:
    """The Ghavamzadeh baseline of thesis §4.3.1 on Fig. 4.3 (the original code's settings on the big field).

    ``n_envs``: environments per run (Q(lambda) keeps one trace per environment).  ``high``:
    :class:`GhavamzadehHigh`, ``low``: :class:`GhavamzadehLow` (both subtask controllers), either as
    dicts of their fields (unknown keys fail by name).
    """
    from ..value import EpsilonGreedyModule, QLambdaLearner, StepDecay

    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs <= 0:
        raise ValueError(f"ghavamzadeh_agent: n_envs must be a positive int (envs_per_run), got {n_envs!r}")
    h = asdict(coerce(GhavamzadehHigh, high, "agent.high"))
    lo = asdict(coerce(GhavamzadehLow, low, "agent.low"))
    n = int(h["n_tiles"])
    explore = EpsilonGreedyModule(StepDecay(value=float(h["epsilon"]), factor=float(h["epsilon_factor"]),
                                            every=int(h["epsilon_every"]), delay=int(h["epsilon_delay"]),
                                            unit="episodes"), n_runs=runs, seed=seed + 104729)
    q = QLambdaLearner(n * n, N_DIRECTIONS, n_runs=runs, n_envs=n_envs, features=OneHot(n * n), exploration=explore,
                       in_dim=1, gamma=float(h["gamma"]), lam=float(h["lam"]), lr=float(h["lr"]),
                       traces=h["traces"], target=h["target"])
    p_s, l_s = _low_level(runs, seed + 7919, lo)
    p_d, l_d = _low_level(runs, seed + 15485, lo)
    horizon = None if lo["horizon"] is None else int(lo["horizon"])
    return ghavamzadeh_graph(q.policy, p_s, p_d, q, l_s, l_d, n_tiles=n, low_horizon=horizon,
                             low_gamma=float(lo["gamma"]), gate_reward=float(h["gate_reward"]))
