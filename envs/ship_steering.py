"""Ship steering (thesis Appendix A.3; Ghavamzadeh & Mahadevan's hierarchical benchmark).

The ship, at ``(x, y)`` with heading ``theta`` and turning rate ``omega``, has to be driven through a
gate.  One control step applies the rudder command ``u`` for ``n`` integration sub-steps of::

    x     <- x + v sin(theta) dt
    y     <- y + v cos(theta) dt
    theta <- theta + omega dt
    omega <- omega + (u - omega) dt / T

with ``v = 3``, ``dt = 0.2``, ``T = 5`` and ``u`` in ``[-pi/12, pi/12]``.  The reward is ``r_out`` when
the ship leaves the field, ``0`` when the last transition crossed the gate, ``-1`` otherwise; leaving the
field and crossing the gate end the episode (``terminated``).  Horizon 5000 control steps (then
``truncated``), gamma 0.99.  Observation ``[x, y, theta, omega]`` ``[*B, 4]``, action ``u`` ``[*B, 1]``.

Presets (thesis Tables A.1/A.2; *(orig)*: the original code's setting where the thesis gives none):

* ``small``: field ``[0, 150]^2``, gate ``(100, 120)-(120, 100)``, ``n = 3``, ``r_out = -100``, start
  ``(0, 0, pi/2, 0)`` *(orig)*.
* ``difficult``: the small field and gate, ``n = 1``, ``r_out = -10000`` (thesis chapter 5).
* ``big``: field ``[0, 1000]^2``, ``n = 3``, ``r_out = -100``, start uniform over the field; gate
  ``(350, 400)-(450, 400)`` *(orig MushroomRL)*; the ReLe gate is ``gate=((900, 920), (920, 900))``.

Where we depart from / make precise the thesis text:

* Leaving the field and crossing the gate are checked after *each* sub-step, as the original code does
  (the thesis only says "in the last transition").  Leaving the field takes precedence when both happen
  in the same sub-step.  An environment that ended in a sub-step is frozen for the remaining sub-steps of
  that control step (the observation is the state at the sub-step that ended the episode; the original
  code breaks out of its loop).  Unlike MushroomRL we do not clip the final position back into the field:
  the observation may lie outside the field by at most one sub-step (``v dt = 0.6`` m).
* Out of the field means ``x`` or ``y`` strictly outside ``[field_low - tol, field_high + tol]``.  ``tol``
  is ``params.boundary_tol``; by default ``0`` in float64 and ``1e-3`` m in float32.  The small preset
  starts exactly on the field's corner heading along ``y = 0``; in float32 ``cos(pi/2) = -4.4e-8`` so
  without the tolerance ``y`` drops below 0 on the first sub-step and every episode ends at once.
  float64 (the default dtype of this environment) needs no tolerance.
* The gate test is a segment-segment intersection of the sub-step's motion ``A -> B`` with the gate
  segment, end points included; parallel or collinear motion never counts as a crossing (as in
  MushroomRL's ``_through_gate``).
* ``theta`` is wrapped to ``[-pi, pi)`` once per control step rather than after each sub-step; the
  dynamics only use ``sin``/``cos`` of it, so this changes nothing but rounding (~1e-16).
* ``u`` is clipped into ``[-u_max, u_max]`` inside the dynamics.
* The ``big`` start: ``x``, ``y`` uniform in the field, ``theta`` uniform in ``[-pi, pi)``, ``omega = 0``
  (the thesis only says "uniform over the field").  ``start="fixed"`` starts every environment at
  ``start_state``.
* Sign convention as in the thesis (``x`` uses ``sin``, ``y`` uses ``cos``: ``theta`` is measured from
  the ``y`` axis); MushroomRL swaps them (``theta`` from the ``x`` axis).

:attr:`ShipSteeringEnv.state_low` / :attr:`ShipSteeringEnv.state_high` are the Table A.1/A.2 state
ranges (``x``, ``y`` the field, ``theta`` ``[-pi, pi]``, ``omega`` ``[-pi/12, pi/12]``), for features.
The observation spec itself is ``Unbounded`` (the position can leave the field by one sub-step).

Implementation: the dynamics run on a feature-major ``[4, N]`` copy of the state (each variable a
contiguous row) with in-place updates, and the gate test uses two affine functions of the position
precomputed from the gate (its signed distance ``f`` and its coordinate along the gate ``h``), evaluated
with one ``addmm`` per sub-step: the motion crosses the gate line at ``lambda = f(A) / (f(A) - f(B))``
and the gate at ``mu = h(A) + lambda (h(B) - h(A))``; it is a crossing iff both are in ``[0, 1]``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch

from ._base import BatchedEnv, wrap_angle

__all__ = ["ShipSteeringParams", "ShipSteeringEnv", "SHIP_STEERING_PRESETS"]

_PI = math.pi


@dataclass(frozen=True)
class ShipSteeringParams:
    """Every constant of the ship steering environment (defaults: the ``small`` preset).

    Attributes:
        v: ship speed (m/s).
        dt: integration sub-step (s).
        T: time constant of the turning-rate response (s).
        u_max: rudder command bound; ``u`` is clipped into ``[-u_max, u_max]``.
        n_steps: integration sub-steps per control step (``n``).
        r_out: reward on leaving the field.
        r_gate: reward on crossing the gate.
        r_step: reward of every other step.
        field_low, field_high: the field is ``[field_low, field_high]^2``.
        gate: the gate's end points ``((x_s, y_s), (x_e, y_e))``.
        start: ``"fixed"`` (every environment starts at ``start_state``) or ``"uniform"`` (``x``, ``y``
            uniform in the field, ``theta`` uniform in ``[-pi, pi)``, ``omega = 0``).
        start_state: ``(x, y, theta, omega)`` of the fixed start.
        boundary_tol: tolerance of the out-of-field test (metres); ``None``: 0 in float64, 1e-3 in float32.
        horizon: control steps before ``truncated``.
        gamma: discount factor.
    """

    v: float = 3.0
    dt: float = 0.2
    T: float = 5.0
    u_max: float = _PI / 12
    n_steps: int = 3
    r_out: float = -100.0
    r_gate: float = 0.0
    r_step: float = -1.0
    field_low: float = 0.0
    field_high: float = 150.0
    gate: tuple = ((100.0, 120.0), (120.0, 100.0))
    start: str = "fixed"
    start_state: tuple = (0.0, 0.0, _PI / 2, 0.0)
    boundary_tol: float | None = None
    horizon: int = 5000
    gamma: float = 0.99

    def validate(self) -> None:
        """Raise ``ValueError`` naming the offending field."""
        for name in ("v", "dt", "T", "u_max"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ValueError(f"ShipSteeringParams.{name} must be a positive finite number, got {val!r}")
        for name in ("n_steps", "horizon"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int) or val <= 0:
                raise ValueError(f"ShipSteeringParams.{name} must be a positive int, got {val!r}")
        if not self.field_high > self.field_low:
            raise ValueError(f"ShipSteeringParams.field_high must exceed field_low, got field_low="
                             f"{self.field_low!r}, field_high={self.field_high!r}")
        try:
            (xs, ys), (xe, ye) = self.gate
            xs, ys, xe, ye = float(xs), float(ys), float(xe), float(ye)
        except (TypeError, ValueError):
            raise ValueError(f"ShipSteeringParams.gate must be ((x_s, y_s), (x_e, y_e)), got "
                             f"{self.gate!r}") from None
        if (xs, ys) == (xe, ye):
            raise ValueError(f"ShipSteeringParams.gate must have two distinct end points, got {self.gate!r}")
        if self.start not in ("fixed", "uniform"):
            raise ValueError(f"ShipSteeringParams.start must be 'fixed' or 'uniform', got {self.start!r}")
        if len(tuple(self.start_state)) != 4:
            raise ValueError(f"ShipSteeringParams.start_state must be (x, y, theta, omega), got "
                             f"{self.start_state!r}")
        if self.boundary_tol is not None and not self.boundary_tol >= 0:
            raise ValueError(f"ShipSteeringParams.boundary_tol must be None or >= 0, got "
                             f"{self.boundary_tol!r}")

    @classmethod
    def from_preset(cls, preset: str = "small", **overrides) -> "ShipSteeringParams":
        """The parameters of ``preset`` (``"small"``, ``"big"``, ``"difficult"``) with ``overrides``."""
        if preset not in SHIP_STEERING_PRESETS:
            raise ValueError(f"preset must be one of {sorted(SHIP_STEERING_PRESETS)}, got {preset!r}")
        return _replace(SHIP_STEERING_PRESETS[preset], **overrides)


def _replace(params: ShipSteeringParams, **overrides) -> ShipSteeringParams:
    names = {f.name for f in dataclasses.fields(ShipSteeringParams)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"unknown ShipSteeringParams override(s) {unknown}; valid names: {sorted(names)}")
    return dataclasses.replace(params, **overrides) if overrides else params


SHIP_STEERING_PRESETS: dict[str, ShipSteeringParams] = {
    "small": ShipSteeringParams(),
    "difficult": ShipSteeringParams(n_steps=1, r_out=-10000.0),
    "big": ShipSteeringParams(field_high=1000.0, gate=((350.0, 400.0), (450.0, 400.0)), start="uniform"),
}


class ShipSteeringEnv(BatchedEnv):
    """Batched ship steering (thesis Appendix A.3; see the module docstring for the departures).

    Args:
        batch_size: leading batch shape, e.g. ``[E]`` or ``[R, E]``.
        preset: ``"small"`` (default), ``"big"`` or ``"difficult"``; ignored when ``params`` is given.
        dtype: ``torch.float64`` (default) or ``torch.float32``.
        device: torch device.
        seed: seed of the environment's generator (used by the ``uniform`` start).
        check_finite: refuse NaN / infinite actions (see :class:`envs._base.BatchedEnv`).
        params: a full :class:`ShipSteeringParams` (then ``preset`` is not used).
        **overrides: fields of :class:`ShipSteeringParams` replaced on top of the preset / ``params``,
            e.g. ``gate=((900, 920), (920, 900))`` (the ReLe gate of the big field) or ``horizon=5``.
    """

    state_dim = 4
    action_dim = 1
    default_dtype = torch.float64

    def __init__(self, batch_size=(1,), preset: str = "small", *, dtype=None, device="cpu", seed=None,
                 check_finite: bool = True, params: ShipSteeringParams | None = None, **overrides):
        if params is None:
            params = ShipSteeringParams.from_preset(preset, **overrides)
            self.preset = preset
        else:
            if not isinstance(params, ShipSteeringParams):
                raise ValueError(f"params must be a ShipSteeringParams, got {type(params).__name__}")
            params = _replace(params, **overrides)
            self.preset = None
        params.validate()
        self.params = params
        self.horizon, self.gamma = params.horizon, params.gamma
        super().__init__(batch_size, dtype=dtype, device=device, seed=seed, check_finite=check_finite)
        self._build_constants()

    # ------------------------------------------------------------------ constants
    def _build_constants(self) -> None:
        p, dt_, dev = self.params, self.dtype_, self.device
        tol = p.boundary_tol
        if tol is None:
            tol = 1e-3 if dt_ == torch.float32 else 0.0
        self.boundary_tol = float(tol)
        F_lo, F_hi = p.field_low, p.field_high
        self.state_low = torch.tensor([F_lo, F_lo, -_PI, -p.u_max], dtype=dt_, device=dev)
        self.state_high = torch.tensor([F_hi, F_hi, _PI, p.u_max], dtype=dt_, device=dev)
        # Gate: r = g_e - g_s.  f(P) = cross(r, P - g_s) (signed distance times |r|),
        # h(P) = (P - g_s) . r / |r|^2 (0 at g_s, 1 at g_e).  One addmm gives [f, h] = W @ P + c.
        (xs, ys), (xe, ye) = ((float(a), float(b)) for a, b in p.gate)
        r0, r1 = xe - xs, ye - ys
        rr = r0 * r0 + r1 * r1
        self._lo, self._hi = F_lo - self.boundary_tol, F_hi + self.boundary_tol
        self._W = torch.tensor([[-r1, r0], [r0 / rr, r1 / rr]], dtype=dt_, device=dev)
        self._c = torch.tensor([[r1 * xs - r0 * ys], [-(xs * r0 + ys * r1) / rr]], dtype=dt_, device=dev)
        self._r_out = torch.tensor(p.r_out, dtype=dt_, device=dev)
        self._r_gate = torch.tensor(p.r_gate, dtype=dt_, device=dev)
        self._r_step = torch.tensor(p.r_step, dtype=dt_, device=dev)
        self._zero = torch.tensor(0.0, dtype=dt_, device=dev)
        self._w_alive = torch.tensor(p.dt / p.T, dtype=dt_, device=dev)
        self._start = torch.tensor([float(s) for s in p.start_state], dtype=dt_, device=dev)

    def _action_bounds(self):
        u = self.params.u_max
        return torch.tensor([-u]), torch.tensor([u])

    # ------------------------------------------------------------------ dynamics
    def _initial_state(self, shape):
        p = self.params
        if p.start == "fixed":
            return self._start.expand(*shape, 4).clone()
        s = torch.zeros((*shape, 4), dtype=self.dtype_, device=self.device)
        s[..., 0:2] = p.field_low + (p.field_high - p.field_low) * self._rand(*shape, 2)
        s[..., 2] = (2 * self._rand(*shape) - 1) * _PI
        return s

    def _dynamics(self, state, action):
        p = self.params
        shape = state.shape[:-1]
        # Feature-major working copy: rows x, y, theta, omega are contiguous [N] vectors.  (Always a
        # copy: for N = 1 ``.t().contiguous()`` would return a view of the caller's state.)
        Z = state.reshape(-1, 4).t().clone(memory_format=torch.contiguous_format)
        x, y, th, om = Z.unbind(0)
        P = Z[:2]
        u = action.reshape(-1).clamp(-p.u_max, p.u_max)
        W, c = self._W, self._c
        vdt, vT, dt, k = p.v * p.dt, p.v * p.T, p.dt, p.dt / p.T
        fa, ha = torch.addmm(c, W, P).unbind(0)
        gate = out = None
        w = None  # per-env dt/T while alive, 0 once ended (None: all alive, first sub-step)
        for j in range(p.n_steps):
            s, co = torch.sin(th), torch.cos(th)
            if w is None:
                x.add_(s, alpha=vdt)
                y.add_(co, alpha=vdt)
                th.add_(om, alpha=dt)
                om.lerp_(u, k)
            else:  # frozen where w == 0: v T s (dt/T) = v s dt, T om (dt/T) = om dt
                x.addcmul_(s, w, value=vT)
                y.addcmul_(co, w, value=vT)
                th.addcmul_(om, w, value=p.T)
                om.lerp_(u, w)
            fb, hb = torch.addmm(c, W, P).unbind(0)
            # The motion A -> B meets the gate line at lam (in [0, 1] on the motion) and the gate at
            # mu (in [0, 1] between its end points).  Parallel motion (fa == fb) gives lam = +-inf or
            # nan, never a crossing; so does a frozen environment (A == B).
            lam = fa / (fa - fb)
            mu = torch.lerp(ha, hb, lam)
            # lam (1 - lam) >= 0 and mu (1 - mu) >= 0 (nan compares False)
            g = torch.minimum(torch.addcmul(lam, lam, lam, value=-1),
                              torch.addcmul(mu, mu, mu, value=-1)) >= 0
            gate = g if gate is None else gate.logical_or_(g)
            # out: max(x, y) > high + tol or min(x, y) < low - tol.  A frozen out-of-field environment
            # stays out, so the last sub-step's flag is the control step's.
            out = torch.maximum(x, y).gt(self._hi).logical_or_(torch.minimum(x, y).lt(self._lo))
            if j + 1 < p.n_steps:
                w = torch.where(out.logical_or(gate), self._zero, self._w_alive)
                fa, ha = fb, hb
        Z[2] = wrap_angle(th)
        next_state = Z.t().reshape(*shape, 4).contiguous()
        reward = torch.where(out, self._r_out, torch.where(gate, self._r_gate, self._r_step))
        terminated = out.logical_or_(gate)
        return next_state, reward.reshape(*shape, 1), terminated.reshape(*shape, 1)
