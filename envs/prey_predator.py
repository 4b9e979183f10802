"""Prey-predator (thesis Appendix A.5; used by the HCGL experiment of thesis §4.3.3).

Two point-like differential-drive robots in the field ``[-5, 5]^2`` with obstacles.  The learning
agent is the predator; the prey follows the fixed evasion policy of A.5 (:meth:`PreyPredatorEnv.
prey_action`).  Both robots integrate, with ``dt = 0.1``::

    x(t+1) = x(t) + cos(theta(t)) v(t) dt
    y(t+1) = y(t) + sin(theta(t)) v(t) dt
    theta(t+1) = theta(t) + omega(t) dt            (wrapped to [-pi, pi))

simultaneously from the state at ``t`` (the prey's action is computed on the state at ``t`` too).
Observation ``[x_pred, y_pred, theta_pred, x_prey, y_prey, theta_prey]`` (``[*B, 6]``); action the
predator's ``[v, omega]`` (``[*B, 2]``), ``v in [0, 1.0]``, ``omega in [-1.666, 1.666]``, clipped
inside the dynamics.  The prey's limits are ``v <= 1.3``, ``|omega| <= 2.1666`` (both robots have the
0.6 m turning radius of A.5).  Reward ``-||prey - predator||`` on the *next* state (A.5); the prey
is caught (``terminated``, absorbing) when that distance is ``< 0.4`` and no obstacle segment
intersects the predator-prey segment (line of sight).  Horizon 500, gamma 0.99.

Obstacles (A.5): the segment ``(1, 3.48)-(5, 3.48)`` and the chain ``(-3, -1.5)-(-3, 1.25)-(-1.48,
1.25)-(-1.48, -1.5)``, plus the four field borders for motion.

Departures / interpretations (A.5 leaves them open; *(orig)* marks choices of the original code,
AIRLab-POLIMI/mushroom_hierarchical):

* **Collisions** *(orig)*: a robot whose move segment ``p -> p + v dt (cos, sin)`` would cross an
  obstacle or border segment stops at ``stop_fraction = 0.99`` of the way to the nearest
  intersection.  Touching counts (segment end points and chain vertices block); parallel or
  collinear moves never block (segments have no area); a robot lying exactly on a segment's line is
  not blocked by that segment (so it can move away).  Float guard: if rounding would put the new
  point (stopped or not) on or beyond a segment that the move's line meets, the robot stays where
  it was (only matters at sub-micrometre distances, e.g. after pushing into a wall, or sliding
  along it, for many steps in float32).  Positions are then clipped to the field.
* **Line of sight** uses the obstacle segments only (the borders cannot separate two points of the
  field) with closed segments: touching an end point blocks the catch.
* **Start** *(orig)*: uniform over the state box (positions in the field, headings in
  ``[-pi, pi)``), redrawing the rows with distance ``<= 0.4`` (bounded retry loop).
* **Prey evasion policy.**  Two are implemented, both batched with masks: the original code's
  (``prey_policy="orig"``, below; the class default and the experiments') and our reading of
  A.5's text (``prey_policy="text"``), rules 1-5:

  1. ``v = 0`` if ``d > 3.0``, ``1.3`` if ``d <= 1.5``, ``0.65`` otherwise (``d`` the distance).
  2. ``omega = clip((1/pi) * wrap(attack - theta_prey), +-2.1666)`` with ``attack`` the angle w.r.t.
     the x axis of the segment *from the predator to the prey* (the direction of flight; A.5 says
     "the segment connecting prey and predator" without orientation, and only this one flees).
  3. *Potential collision within 1.5 m*: the ray ``prey -> prey + 1.5 (cos, sin)(theta_prey)``
     hits an obstacle or border segment (``t in (0, 1]``).  The nearest hit segment decides.
  4. *"Rotates in the direction of the biggest angle at maximum angular velocity"*: the hit segment
     makes two angles with the incoming ray at the hit point, one on each side; the prey turns
     toward the wall direction ``d in {s, -s}`` on the side of the larger one, which is the one with
     ``heading . d >= 0`` (the wall direction it is already drifting toward, i.e. the smaller turn
     to become parallel to the wall; ``s`` on a tie).  ``omega = 2.1666 * sign(heading x d)``
     (the cross product is never 0: a ray parallel to a segment does not hit it).  This does not
     depend on how the segment is oriented.  ``wall_turn="back"`` is the other reading (the angles
     measured against the forward ray): the turn toward ``-d``, the larger one, back the way the
     prey came.  The reading matters for the catch times (docs/prey_predator.md, "Why the
     predator does not finish").
  5. *"If following this rotation the prey is closer than 0.9 m to another obstacle, the rotation is
     inverted"*: the heading after one step of that rotation, ``theta_prey + omega dt``, is cast as
     a ray of length 0.9; if it hits any segment other than the one found in 3 (each chain link and
     each border is its own "obstacle"), ``omega`` changes sign.  No re-check after inverting.

  The look-ahead is done whatever the speed (also when ``v = 0``), as A.5 computes ``omega``
  independently of ``v``.  The rays of 3 and both candidates of 5 are cast in one batched pass.
* **The original's prey** (``prey_policy="orig"``): the controller of the original code
  (``mushroom_hierarchical/environments/prey_predator.py`` of AIRLab-POLIMI/mushroom_hierarchical,
  whose obstacles, start rule, reward, catch test and horizon are the ones above), re-implemented
  batched.  It differs from our reading of the text in three places:

  a. The gain ``k = 1/pi`` is *per control step* (the original's actions are per-step
     increments): ``omega dt = k * wrap(attack - theta_prey)``, i.e. ``omega = k / dt * error``,
     10x the text reading's gain, still clipped to ``+-2.1666``.
  b. The look-ahead ray (``1.5 m``) is cast along the *direction of flight* ``attack``, not the
     heading, and only when ``v > 0`` (``d <= 3``).  If it hits a segment (the nearest decides), the
     prey steers, with the same proportional law, toward ``attack + sign * pi/2``: ``sign = +1`` if
     the segment's direction (oriented toward ``+x``, or ``+y`` if vertical) lies in ``[0, pi/2]``
     counter-clockwise of ``attack`` or at least ``pi/2`` clockwise of it, else ``-1`` (the side of
     the wall direction closer to the direction of flight).
  c. The inversion ray (``0.9 m``) points *sideways*, along ``theta_prey + sign * pi/2``; if it
     hits any segment (the first one included), ``sign`` flips and the prey turns at the maximum
     rate that way (``error = sign * pi``).
* The dynamics do not freeze a caught state: like the other environments, ``terminated`` is the
  absorbing flag and TorchRL resets the row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ._base import BatchedEnv, wrap_angle
from .geometry import segment_hit_times, segments_tensors

__all__ = ["PreyPredatorParams", "PreyPredatorEnv"]

_OBSTACLES = (
    (1.0, 3.48, 5.0, 3.48),
    (-3.0, -1.5, -3.0, 1.25),
    (-3.0, 1.25, -1.48, 1.25),
    (-1.48, 1.25, -1.48, -1.5),
)


@dataclass(frozen=True)
class PreyPredatorParams:
    """Every constant of the prey-predator environment (thesis A.5, Table A.4)."""

    field_low: float = -5.0
    field_high: float = 5.0
    dt: float = 0.1
    predator_v_max: float = 1.0
    predator_omega_max: float = 1.666
    prey_v_max: float = 1.3
    prey_omega_max: float = 2.1666
    catch_radius: float = 0.4
    #: obstacle segments ``(x1, y1, x2, y2)``; the four field borders are added for motion.
    obstacles: tuple = _OBSTACLES
    stop_fraction: float = 0.99
    # prey evasion policy (A.5)
    prey_far: float = 3.0            # v = 0 beyond this distance
    prey_near: float = 1.5           # v = prey_v_near within this distance
    prey_v_mid: float = 0.65
    prey_v_near: float = 1.3
    prey_gain: float = 1.0 / math.pi
    collision_lookahead: float = 1.5
    invert_distance: float = 0.9
    #: rule 4's reading (module docstring): "along" turns to slide along the wall, "back" away from it
    wall_turn: str = "along"
    #: "orig": the original code's controller (module docstring, "The original's prey"; the
    #: experiments' prey); "text": rules 1-5, our reading of A.5's text (``wall_turn`` applies).
    prey_policy: str = "orig"
    start_min_distance: float = 0.4  # (orig) start rows with distance <= this are redrawn
    start_max_retries: int = 100
    horizon: int = 500
    gamma: float = 0.99

    def validate(self) -> None:
        def bad(name, want):
            raise ValueError(f"PreyPredatorParams.{name} must be {want}, got {getattr(self, name)!r}")
        if not self.field_low < self.field_high:
            bad("field_high", f"> field_low = {self.field_low}")
        for name in ("dt", "predator_v_max", "predator_omega_max", "prey_v_max", "prey_omega_max",
                     "catch_radius", "prey_far", "prey_near", "collision_lookahead", "invert_distance"):
            if not getattr(self, name) > 0:
                bad(name, "> 0")
        if self.wall_turn not in ("along", "back"):
            bad("wall_turn", '"along" or "back"')
        if self.prey_policy not in ("text", "orig"):
            bad("prey_policy", '"text" or "orig"')
        if not 0 < self.stop_fraction < 1:
            bad("stop_fraction", "in (0, 1)")
        if not self.prey_near <= self.prey_far:
            bad("prey_near", f"<= prey_far = {self.prey_far}")
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            bad("horizon", "a positive int")
        if not (isinstance(self.start_max_retries, int) and self.start_max_retries >= 1):
            bad("start_max_retries", "a positive int")
        if not 0 < self.gamma <= 1:
            bad("gamma", "in (0, 1]")
        try:
            ok = all(len(s) == 4 for s in self.obstacles)
        except TypeError:
            ok = False
        if not ok:
            bad("obstacles", "a sequence of (x1, y1, x2, y2) segments")

    def borders(self) -> tuple:
        lo, hi = self.field_low, self.field_high
        return ((lo, lo, hi, lo), (hi, lo, hi, hi), (hi, hi, lo, hi), (lo, hi, lo, lo))


class PreyPredatorEnv(BatchedEnv):
    """Batched prey-predator (thesis A.5).  See the module docstring for the rules.

    Args:
        batch_size, dtype, device, seed, check_finite: as :class:`envs._base.BatchedEnv`.
        params: a :class:`PreyPredatorParams`; or give its fields as keyword ``overrides``
            (e.g. ``horizon=10``).
    """

    state_dim = 6
    action_dim = 2

    def __init__(self, batch_size=(1,), *, params: PreyPredatorParams | None = None, dtype=None,
                 device="cpu", seed=None, check_finite: bool = True, **overrides):
        params = params or PreyPredatorParams(**overrides)
        params.validate()
        self.params = params
        self.horizon, self.gamma = params.horizon, params.gamma
        super().__init__(batch_size, dtype=dtype, device=device, seed=seed, check_finite=check_finite)
        dt_, dev = self.dtype_, self.device
        self.n_obstacles = len(params.obstacles)
        # interior obstacles first, then the borders: segs[:n_obstacles] are the line-of-sight ones
        self._segs = segments_tensors(tuple(params.obstacles) + params.borders(), dt_, dev)
        self._obst = tuple(v[: self.n_obstacles] for v in self._segs)
        self._seg_ids = torch.arange(len(self._segs[0]), device=dev)
        self._ray_lengths = torch.tensor([params.collision_lookahead, params.invert_distance,
                                          params.invert_distance], dtype=dt_, device=dev)
        k = lambda val: torch.tensor(val, dtype=dt_, device=dev)  # noqa: E731 (0-d constants)
        self._zero, self._v_near, self._v_mid = k(0.0), k(params.prey_v_near), k(params.prey_v_mid)
        self._w_max = k(params.prey_omega_max)
        self._pred_hi = torch.tensor([params.predator_v_max, params.predator_omega_max], dtype=dt_,
                                     device=dev)
        self._pred_lo = torch.tensor([0.0, -params.predator_omega_max], dtype=dt_, device=dev)

    # ------------------------------------------------------------------ specs
    def _action_bounds(self):
        p = self.params
        return (torch.tensor([0.0, -p.predator_omega_max]),
                torch.tensor([p.predator_v_max, p.predator_omega_max]))

    def _observation_bounds(self):
        p = self.params
        lo = torch.tensor([p.field_low, p.field_low, -math.pi] * 2, dtype=torch.float64)
        hi = torch.tensor([p.field_high, p.field_high, math.pi] * 2, dtype=torch.float64)
        return lo, hi

    # ------------------------------------------------------------------ start
    def _draw_state(self, shape) -> torch.Tensor:
        p = self.params
        u = self._rand(*shape, 6)
        lo = torch.tensor([p.field_low, p.field_low, -math.pi] * 2, dtype=self.dtype_, device=self.device)
        hi = torch.tensor([p.field_high, p.field_high, math.pi] * 2, dtype=self.dtype_, device=self.device)
        state = lo + (hi - lo) * u
        state[..., 2::3] = wrap_angle(state[..., 2::3])
        return state

    def _initial_state(self, shape):
        p = self.params
        state = self._draw_state(shape)
        for _ in range(p.start_max_retries):
            bad = self.distance(state) <= p.start_min_distance
            if not bool(bad.any()):
                return state
            state = torch.where(bad.unsqueeze(-1), self._draw_state(shape), state)
        raise RuntimeError(f"could not draw start states with distance > {p.start_min_distance} in "
                           f"{p.start_max_retries} retries; check PreyPredatorParams")

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def distance(state: torch.Tensor) -> torch.Tensor:
        """Predator-prey distance ``[*B]``."""
        return torch.hypot(state[..., 3] - state[..., 0], state[..., 4] - state[..., 1])

    def line_of_sight(self, state: torch.Tensor) -> torch.Tensor:
        """``[*B]`` bool: no obstacle segment intersects the predator-prey segment."""
        xp, yp, xq, yq = state[..., 0], state[..., 1], state[..., 3], state[..., 4]
        _, hit, _, _ = segment_hit_times(xp, yp, xq - xp, yq - yp, self._obst)
        return ~hit.any(-1)

    def prey_action(self, state: torch.Tensor) -> torch.Tensor:
        """The prey's evasion action ``[v, omega]`` (``[*B, 2]``) on ``state`` (thesis A.5; the
        concrete rules are numbered 1-5 in the module docstring, ``prey_policy="orig"`` a-c)."""
        if self.params.prey_policy == "orig":
            return self._prey_action_orig(state)
        p = self.params
        xp, yp = state[..., 0], state[..., 1]
        xq, yq, th = state[..., 3], state[..., 4], state[..., 5]
        dx, dy = xq - xp, yq - yp
        dist = torch.hypot(dx, dy)
        v = self._prey_speed(dist)                               # 1. speed bands
        # 2. proportional heading control toward the direction of flight
        err = wrap_angle(torch.atan2(dy, dx) - th)
        omega = (p.prey_gain * err).clamp(-p.prey_omega_max, p.prey_omega_max)
        # 3. + 5. cast the look-ahead ray and both candidate rotated rays in one pass: [*B, 3, S]
        turn = p.prey_omega_max * p.dt
        angles = torch.stack([th, th + turn, th - turn], dim=-1)
        lengths = self._ray_lengths
        c, s = torch.cos(angles), torch.sin(angles)
        t, hit, _, _ = segment_hit_times(xq.unsqueeze(-1), yq.unsqueeze(-1), lengths * c,
                                         lengths * s, self._segs, open_start=True)
        idx = t[..., 0, :].argmin(dim=-1)
        collide = hit[..., 0, :].any(-1)
        # 4. turn toward the wall direction d (+-s) with heading . d >= 0: sign(h x d)
        _, _, sx, sy = self._segs
        hx, hy = c[..., 0], s[..., 0]
        wsx, wsy = sx[idx], sy[idx]
        ccw = ((hx * wsy - hy * wsx) >= 0) == ((hx * wsx + hy * wsy) >= 0)
        if p.wall_turn == "back":
            ccw = ~ccw
        # 5. invert if the rotated ray (ccw -> candidate 1, cw -> candidate 2) hits another segment
        other = hit[..., 1:, :] & (self._seg_ids != idx.unsqueeze(-1)).unsqueeze(-2)
        other = other.any(-1)                                  # [*B, 2]
        invert = torch.where(ccw, other[..., 0], other[..., 1])
        ccw = ccw ^ invert
        avoid = torch.where(ccw, self._w_max, -self._w_max)
        omega = torch.where(collide, avoid, omega)
        return torch.stack([v, omega], dim=-1)

    def _prey_speed(self, dist):
        """Rule 1, the speed bands (both policies)."""
        p = self.params
        v = torch.where(dist <= p.prey_near, self._v_near, self._v_mid)
        return torch.where(dist > p.prey_far, self._zero, v)

    def _prey_action_orig(self, state: torch.Tensor) -> torch.Tensor:
        """The original code's prey controller (module docstring, "The original's prey", a-c)."""
        p = self.params
        xp, yp = state[..., 0], state[..., 1]
        xq, yq, th = state[..., 3], state[..., 4], state[..., 5]
        dx, dy = xq - xp, yq - yp
        v = self._prey_speed(torch.hypot(dx, dy))
        attack = torch.atan2(dy, dx)
        err = wrap_angle(attack - th)
        # b. the flight-direction look-ahead (closed ray, as the original's intersection test)
        L = p.collision_lookahead
        t, hit, _, _ = segment_hit_times(xq, yq, L * torch.cos(attack), L * torch.sin(attack),
                                         self._segs)
        collide = hit.any(-1) & (v > 0)
        idx = t.argmin(dim=-1)
        sx, sy = self._segs[2][idx], self._segs[3][idx]
        flip = (sx < 0) | ((sx == 0) & (sy < 0))
        ang = wrap_angle(torch.atan2(torch.where(flip, -sy, sy), torch.where(flip, -sx, sx)) - attack)
        half = math.pi / 2
        sign = torch.where(((ang >= 0) & (ang <= half)) | (ang <= -half), 1.0, -1.0).to(th.dtype)
        err_avoid = wrap_angle(attack + sign * half - th)
        # c. the sideways inversion ray
        side = th + sign * half
        D = p.invert_distance
        lateral = segment_hit_times(xq, yq, D * torch.cos(side), D * torch.sin(side),
                                    self._segs)[1].any(-1)
        err_avoid = torch.where(lateral, -sign * math.pi, err_avoid)
        err = torch.where(collide, err_avoid, err)
        # a. the gain is per control step
        omega = (p.prey_gain / p.dt * err).clamp(-p.prey_omega_max, p.prey_omega_max)
        return torch.stack([v, omega], dim=-1)

    def _move(self, x, y, th, v, omega):
        """Differential-drive step with the 99% stop rule; all inputs ``[*B, R]`` (R robots)."""
        p = self.params
        rx = torch.cos(th) * v * p.dt
        ry = torch.sin(th) * v * p.dt
        t, hit, side, within = segment_hit_times(x, y, rx, ry, self._segs, open_start=True)
        tstar = t.min(dim=-1).values
        f = torch.where(hit.any(-1), p.stop_fraction * tstar, 1.0)
        nx, ny = x + f * rx, y + f * ry
        # float guard: rounding must not put the new point on or beyond a segment that the move's
        # line meets (checked on the computed point itself, for blocked and free moves alike)
        ax, ay, sx, sy = self._segs
        side_new = (ax - nx.unsqueeze(-1)) * sy - (ay - ny.unsqueeze(-1)) * sx
        flipped = (within & (side != 0) & (side_new * side <= 0)).any(-1)
        nx, ny = torch.where(flipped, x, nx), torch.where(flipped, y, ny)
        nx = nx.clamp(p.field_low, p.field_high)
        ny = ny.clamp(p.field_low, p.field_high)
        return nx, ny, wrap_angle(th + omega * p.dt)

    # ------------------------------------------------------------------ dynamics
    def _dynamics(self, state, action):
        p = self.params
        a = torch.maximum(torch.minimum(action, self._pred_hi), self._pred_lo)
        prey = self.prey_action(state)
        # both robots at once: [*B, 2] = (predator, prey)
        x = state[..., 0::3]
        y = state[..., 1::3]
        th = state[..., 2::3]
        v = torch.stack([a[..., 0], prey[..., 0]], dim=-1)
        w = torch.stack([a[..., 1], prey[..., 1]], dim=-1)
        nx, ny, nth = self._move(x, y, th, v, w)
        next_state = torch.stack([nx[..., 0], ny[..., 0], nth[..., 0],
                                  nx[..., 1], ny[..., 1], nth[..., 1]], dim=-1)
        dist = self.distance(next_state)
        terminated = (dist < p.catch_radius) & self.line_of_sight(next_state)
        return next_state, -dist.unsqueeze(-1), terminated.unsqueeze(-1)
