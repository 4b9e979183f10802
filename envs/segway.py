"""Segway: an inverted pendulum on a wheel with position control (thesis Appendix A.4).

State / observation ``[s, alpha, d_alpha, d_beta]`` (shape ``[*B, 4]``): linear position of the
wheel ``s``, pendulum angle ``alpha``, its angular velocity ``omega_alpha = d alpha`` and the wheel's
angular velocity ``omega_beta = d beta``.  Action: the wheel torque ``u`` (shape ``[*B, 1]``), box
``[-u_max, u_max] = [-5, 5]``; out-of-box torques are clipped inside the dynamics.  The torque is
held constant over one control period ``dt``.

Dynamics (thesis A.4, parameters of Table A.3)::

    d alpha   = omega_alpha
    d beta    = omega_beta                      (beta itself is not part of the state)
    d s       = -omega_beta * r
    d omega_a = -(h2 l M_p r omega_a^2 sin(alpha) - g h1 l M_p sin(alpha) + (h2 + h1) u) / (h1 h3 - h2^2)
    d omega_b =  (h3 l M_p r omega_a^2 sin(alpha) - g h2 l M_p sin(alpha) + (h3 + h2) u) / (h1 h3 - h2^2)
    h1 = (M_r + M_p) r^2 + I_r,   h2 = M_p r l cos(alpha),   h3 = l^2 M_p + I_p

Reward ``-x' Q x`` with ``Q = diag(10, 3, 0.1, 0.1)``; ``-10000`` and an absorbing state
(``terminated``) when ``|alpha| > pi/2`` (fall) or ``|s| > 2`` (out).  Horizon 1500 (``truncated``),
gamma 0.99, start ``[-1, pi/8, 0, 0]``.

Where we depart from, or choose within, the thesis text:

* **Denominator typo.**  The thesis prints the second denominator as ``h2 h3 - h2^2``; both are
  ``h1 h3 - h2^2`` (the determinant of the mass matrix), as in the original code *(orig, confirmed)*.
* **Integrator.**  The original integrates each action with an adaptive solver (``odeint``).  We use
  a fixed-step explicit Runge-Kutta method, batched over environments, with ``n_substeps`` equal
  steps per control period.  The dynamics are fast (a full torque changes ``omega_alpha`` by ~10 rad/s
  within one 0.02 s period, and the upright equilibrium is unstable with a time constant of ~0.1 s),
  so classical RK4 needs ~16 sub-steps per 0.02 s to stay within 1e-6 of a tight adaptive
  solution over a few periods; the 12-stage 8th-order Dormand-Prince tableau (the one inside
  DOP853, used here at a fixed step, without its error estimator) reaches ~1e-8 with 2 sub-steps
  at a fraction of that cost.  Default: ``integrator="dop853"``, ``n_substeps=None`` meaning
  ``ceil(dt / 0.01)`` (2 at the thesis ``dt``); ``integrator="rk4"`` is available (by default with
  ``ceil(dt / 0.00125)`` sub-steps, 16 at the thesis ``dt``: 64 stage evaluations per period against
  DOP853's 24, for similar accuracy).
  In float32 (the default dtype) rounding dominates: trajectories agree with float64 to ~1e-5
  relative.  The environment is not differentiable (the integrator writes into reused buffers).
* **Control period.**  The thesis text says the torque is applied for ``dt = 0.02`` s (our default);
  Table A.3 lists ``dt = 1e-2`` and the original code integrates over 0.01 s (``dt=0.01``).
* **Reward on the next state.**  The thesis writes ``r(t) = -x(t) Q x(t)'``.  Fall/out can only be
  detected after the transition, so the absorbing test and the quadratic cost both use the state
  reached by the transition (as the original code does).
* **gamma.**  The thesis gives both 0.99 and 0.9; 0.99 is the default.
* **Start.**  ``start="thesis"``: ``x0 = [-1, pi/8, 0, 0]``; ``start="orig"``: the same with
  ``alpha = -pi/8`` *(orig)*; ``start="random"``: the same with ``alpha ~ U[-pi/4, pi/4]`` *(orig option)*.
* **Angle wrapping.**  The original wraps ``alpha`` to ``[-pi, pi)`` after each step
  (``wrap_alpha=True``); off by default.  It cannot change the fall test (one step from
  ``|alpha| <= pi/2`` cannot reach ``|alpha| >= 3 pi / 2``), only the observation after a fall.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ._base import BatchedEnv, wrap_angle

__all__ = ["SegwayParams", "SegwayEnv", "segway_derivatives", "TABLEAUS"]

_STARTS = ("thesis", "orig", "random")
# Largest sub-step keeping trajectories within ~1e-6 (float64) of a tight adaptive solution over
# 0.5 s of hard closed-loop motion (|torque| up to 5, |d_beta| up to ~20): see tests/envs/test_segway.py.
_DEFAULT_MAX_SUBSTEP = {"dop853": 0.01, "rk4": 0.00125}

# Explicit Runge-Kutta tableaus (A lower-triangular rows, weights b).  DOP853: the 12-stage 8th-order
# solution of Dormand & Prince (Hairer, Norsett & Wanner, "Solving ODEs I", code dop853.f), the
# same numbers as scipy.integrate._ivp.dop853_coefficients.A[:12, :12] / .B (checked in the tests).
TABLEAUS: dict[str, tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]] = {
    "rk4": (
        ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
        (1 / 6, 1 / 3, 1 / 3, 1 / 6),
    ),
    "dop853": (
        (
            (),
            (0.05260015195876773,),
            (0.0197250569845379, 0.0591751709536137),
            (0.02958758547680685, 0.0, 0.08876275643042054),
            (0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792),
            (0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242),
            (0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125),
            (0.03709200011850479, 0.0, 0.0, 0.17038392571223998, 0.10726203044637328,
             -0.015319437748624402, 0.008273789163814023),
            (0.6241109587160757, 0.0, 0.0, -3.3608926294469414, -0.868219346841726, 27.59209969944671,
             20.154067550477894, -43.48988418106996),
            (0.47766253643826434, 0.0, 0.0, -2.4881146199716677, -0.590290826836843, 21.230051448181193,
             15.279233632882423, -33.28821096898486, -0.020331201708508627),
            (-0.9371424300859873, 0.0, 0.0, 5.186372428844064, 1.0914373489967295, -8.149787010746927,
             -18.52006565999696, 22.739487099350505, 2.4936055526796523, -3.0467644718982196),
            (2.273310147516538, 0.0, 0.0, -10.53449546673725, -2.0008720582248625, -17.9589318631188,
             27.94888452941996, -2.8589982771350235, -8.87285693353063, 12.360567175794303,
             0.6433927460157636),
        ),
        (0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
         -5.801203960010585, 0.3111643669578199, -0.1521609496625161, 0.20136540080403034,
         0.04471061572777259),
    ),
}


@dataclass(frozen=True)
class SegwayParams:
    """Every constant of the Segway (thesis Appendix A.4, Table A.3).

    Physical: wheel mass ``M_r = 0.3 * 2``, pendulum mass ``M_p``, pendulum inertia ``I_p``, wheel
    inertia ``I_r = 4.54e-4 * 2``, pendulum length ``l``, wheel radius ``r``, gravity ``g``.
    Control: torque bound ``u_max``; control period ``dt`` (0.02 thesis text, 0.01 *(orig)* / Table
    A.3); ``integrator`` (``"dop853"`` or ``"rk4"``, see the module doc) with ``n_substeps`` fixed
    steps per period (``None``: ``ceil(dt / max_substep)``, see :attr:`substeps`).  Task: ``Q`` diagonal cost weights of
    ``[s, alpha, d_alpha, d_beta]``, ``fall_reward`` for fall/out, bounds ``alpha_max``/``s_max``,
    ``horizon``, ``gamma``.  Start: ``start`` in ``("thesis", "orig", "random")``, ``x0``,
    ``orig_alpha``, ``random_alpha`` (see the module doc).
    """

    M_r: float = 0.6
    M_p: float = 2.55
    I_p: float = 2.6e-2
    I_r: float = 9.08e-4
    l: float = 0.138
    r: float = 0.055
    g: float = 9.81
    u_max: float = 5.0
    dt: float = 0.02
    integrator: str = "dop853"
    n_substeps: int | None = None
    max_substep: float | None = None
    Q: tuple[float, float, float, float] = (10.0, 3.0, 0.1, 0.1)
    fall_reward: float = -10000.0
    alpha_max: float = math.pi / 2
    s_max: float = 2.0
    horizon: int = 1500
    gamma: float = 0.99
    start: str = "thesis"
    x0: tuple[float, float, float, float] = (-1.0, math.pi / 8, 0.0, 0.0)
    orig_alpha: float = -math.pi / 8
    random_alpha: float = math.pi / 4
    wrap_alpha: bool = False

    def validate(self) -> None:
        for name in ("M_r", "M_p", "I_p", "I_r", "l", "r", "g", "u_max", "dt", "max_substep",
                     "alpha_max", "s_max"):
            v = getattr(self, name)
            if v is None and name == "max_substep":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ValueError(f"SegwayParams.{name} must be a positive number, got {v!r}")
        n = self.n_substeps
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n <= 0):
            raise ValueError(f"SegwayParams.n_substeps must be a positive int or None (auto), got {n!r}")
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, int) or h <= 0:
            raise ValueError(f"SegwayParams.horizon must be a positive int (default 1500), got {h!r}")
        if self.start not in _STARTS:
            raise ValueError(f"SegwayParams.start must be one of {_STARTS}, got {self.start!r}")
        if self.integrator not in TABLEAUS:
            raise ValueError(f"SegwayParams.integrator must be one of {tuple(TABLEAUS)}, got "
                             f"{self.integrator!r}")
        if len(self.Q) != 4 or len(self.x0) != 4:
            raise ValueError(f"SegwayParams.Q and SegwayParams.x0 must have 4 entries [s, alpha, d_alpha, "
                             f"d_beta]; got Q={self.Q!r}, x0={self.x0!r}")

    @property
    def substeps(self) -> int:
        """Number of integrator steps per control period: ``n_substeps``, or else
        ``ceil(dt / max_substep)`` with ``max_substep`` defaulting to the integrator's step for
        ~1e-6 trajectory accuracy (``_DEFAULT_MAX_SUBSTEP``: 0.01 s for dop853, 0.00125 s for rk4)."""
        if self.n_substeps is not None:
            return self.n_substeps
        h = self.max_substep if self.max_substep is not None else _DEFAULT_MAX_SUBSTEP[self.integrator]
        return max(1, math.ceil(self.dt / h - 1e-9))


def segway_derivatives(alpha, omega_a, u, p: SegwayParams = SegwayParams()):
    """Reference right-hand side ``(d omega_a, d omega_b)`` written as in the thesis, with the
    corrected denominator.  Works on tensors or floats; ``d alpha = omega_a`` and
    ``d s = -omega_b r`` are trivial.  Slow and plain: for checks, not for the environment."""
    sin, cos = (torch.sin, torch.cos) if torch.is_tensor(alpha) else (math.sin, math.cos)
    h1 = (p.M_r + p.M_p) * p.r ** 2 + p.I_r
    h2 = p.M_p * p.r * p.l * cos(alpha)
    h3 = p.l ** 2 * p.M_p + p.I_p
    sa = sin(alpha)
    den = h1 * h3 - h2 ** 2
    dwa = -(h2 * p.l * p.M_p * p.r * omega_a ** 2 * sa - p.g * h1 * p.l * p.M_p * sa + (h2 + h1) * u) / den
    dwb = (h3 * p.l * p.M_p * p.r * omega_a ** 2 * sa - p.g * h2 * p.l * p.M_p * sa + (h3 + h2) * u) / den
    return dwa, dwb


class SegwayEnv(BatchedEnv):
    """Batched Segway (thesis Appendix A.4; see the module docstring for the equations and departures).

    Observation ``[*B, 4]`` = ``[s, alpha, d_alpha, d_beta]`` (unbounded: velocities have no box, and
    the terminal state of a fall lies outside the angle bounds); action ``[*B, 1]`` torque,
    ``Bounded(-u_max, u_max)``.

    Args:
        batch_size: leading batch shape, e.g. ``[E]`` or ``[R, E]``.
        params: a :class:`SegwayParams`; or give its fields as keyword ``overrides``
            (e.g. ``dt=0.01, start="random"``).
        dtype, device, seed, check_finite: see :class:`envs._base.BatchedEnv`.
    """

    state_dim = 4
    action_dim = 1

    def __init__(self, batch_size=(1,), *, params: SegwayParams | None = None, dtype=None, device="cpu",
                 seed=None, check_finite: bool = True, **overrides):
        if params is not None and overrides:
            raise ValueError(f"SegwayEnv: give either params or SegwayParams field overrides, not both "
                             f"(got overrides {sorted(overrides)})")
        try:
            p = params or SegwayParams(**overrides)
        except TypeError as e:
            raise ValueError(f"SegwayEnv: unknown SegwayParams field in {sorted(overrides)} ({e})") from None
        p.validate()
        self.params = p
        self.horizon, self.gamma = p.horizon, p.gamma
        super().__init__(batch_size, dtype=dtype, device=device, seed=seed, check_finite=check_finite)
        self._ws_cache: dict = {}
        self._precompute()

    # ------------------------------------------------------------------ constants
    def _precompute(self) -> None:
        """Constants of the right-hand side and the integrator's stage / update matrices.

        Work array ``Z`` of shape ``[2, S + 2, N]`` (``S`` stages, ``N`` envs), one per sub-step:
        ``Z[0] = [alpha, w_a, za_1 .. za_S]`` and ``Z[1] = [s, w_b, zb_1 .. zb_S]``, where the scaled
        stage accelerations written by :meth:`_accel` are ``d w_a = -za_i`` and ``d w_b = h3 zb_i``.
        Because ``d alpha = w_a`` and ``d s = -r w_b`` and the accelerations do not depend on ``s`` or
        ``w_b``, the stage inputs are ``alpha_i = alpha + h c_i w_a + h^2 (A A)_i . k_a`` and
        ``w_i = w_a + h A_i . k_a`` (the Runge-Kutta-Nystrom form of the same method): one small
        matrix product with ``Z[0, :2 + i]``.  The sub-step update is one linear map of ``Z``:
        ``alpha' = alpha + h w_a + h^2 (b A) . k_a``, ``w_a' = w_a + h b . k_a`` and likewise
        ``s' = s - r (h w_b + h^2 (b A) . k_b)``, ``w_b' = w_b + h b . k_b``.
        """
        p = self.params
        dt, dev = self.dtype_, self.device
        h1 = (p.M_r + p.M_p) * p.r ** 2 + p.I_r
        h3 = p.l ** 2 * p.M_p + p.I_p
        c = p.M_p * p.r * p.l               # h2 = c cos(alpha)
        A = p.l * p.M_p * p.r               # coefficient of h_i w_a^2 sin(alpha)
        G = p.g * p.l * p.M_p               # coefficient of g h_i sin(alpha)
        # den = h1 h3 - c^2 cos^2 = (h1 h3 - c^2) + c^2 sin^2
        self._den0 = torch.tensor(h1 * h3 - c * c, dtype=dt, device=dev)
        self._k = dict(h1=h1, c=c, c2=c * c, A=A, Gh1=G * h1, c_h1h3=c / (h1 * h3))

        rows, b = TABLEAUS[p.integrator]
        S = len(b)
        Am = torch.zeros(S, S, dtype=torch.float64)
        for i, row in enumerate(rows):
            Am[i, :len(row)] = torch.tensor(row, dtype=torch.float64)
        bv = torch.tensor(b, dtype=torch.float64)
        cv, AA, bA = Am.sum(1), Am @ Am, bv @ Am
        n = p.substeps
        hs = p.dt / n
        stage = []
        for i in range(1, S):
            M = torch.zeros(2, 2 + i, dtype=torch.float64)     # acts on Z[0, :2 + i]
            M[0, 0], M[0, 1], M[1, 1] = 1.0, hs * cv[i], 1.0
            M[0, 2:] = -hs * hs * AA[i, :i]                    # k_a = -za
            M[1, 2:] = -hs * Am[i, :i]
            stage.append(M.to(dt).to(dev))
        W = S + 2
        F = torch.zeros(4, 2, W, dtype=torch.float64)         # rows [s, alpha, w_a, w_b] of F @ Z
        F[0, 1, 0], F[0, 1, 1] = 1.0, -p.r * hs
        F[0, 1, 2:] = -p.r * hs * hs * h3 * bA                 # k_b = h3 zb
        F[1, 0, 0], F[1, 0, 1] = 1.0, hs
        F[1, 0, 2:] = -hs * hs * bA
        F[2, 0, 1] = 1.0
        F[2, 0, 2:] = -hs * bv
        F[3, 1, 1] = 1.0
        F[3, 1, 2:] = hs * h3 * bv
        F = F.reshape(4, 2 * W)
        self._S, self._n, self._W = S, n, W
        self._stage = stage
        self._F = F.to(dt).to(dev)                             # F @ Z: rows [s, alpha, w_a, w_b]
        # Intermediate sub-steps: the next Z's [alpha, w_a, s, w_b] rows.
        self._Fnext = F[[1, 2, 0, 3]].contiguous().to(dt).to(dev)
        self._q = torch.tensor([[-q] for q in p.Q], dtype=dt, device=dev)          # [4, 1]
        inf = math.inf
        self._bounds = torch.tensor([p.s_max, p.alpha_max, inf, inf], dtype=dt, device=dev)

    # ------------------------------------------------------------------ specs
    def _action_bounds(self):
        u = self.params.u_max
        return torch.tensor([-u]), torch.tensor([u])

    # ------------------------------------------------------------------ reset
    def _initial_state(self, shape):
        p = self.params
        x = torch.tensor(p.x0, dtype=self.dtype_, device=self.device).expand(*shape, 4).clone()
        if p.start == "orig":
            x[..., 1] = p.orig_alpha
        elif p.start == "random":
            x[..., 1] = (2 * self._rand(*shape) - 1) * p.random_alpha
        return x

    # ------------------------------------------------------------------ dynamics
    def _accel(self, a, w, u, h1u, za, zb, zab):
        """Stage accelerations at ``(alpha, w_a)`` for the period's torque ``u``, in 9 tensor ops.

        With ``sa, ca = sin, cos(alpha)``, ``P = u + A w^2 sa`` and ``R = h1 u - G h1 sa``::

            num_a = c ca P + R                 d w_a = -num_a / den
            num_b = h3 (P + c/(h1 h3) ca R)    d w_b =  num_b / den
            den   = (h1 h3 - c^2) + c^2 sa^2

        (``num_b`` is the thesis ``h3 l M_p r w^2 sa - g h2 l M_p sa + (h3 + h2) u`` regrouped).
        Writes ``za = num_a / den`` and ``zb = num_b / (h3 den)`` into the rows ``zab = [za; zb]``.
        """
        k = self._k
        sa = torch.sin(a)
        ca = torch.cos(a)
        den = torch.addcmul(self._den0, sa, sa, value=k["c2"])
        P = torch.addcmul(u, w * w, sa, value=k["A"])
        R = torch.add(h1u, sa, alpha=-k["Gh1"])
        torch.addcmul(R, ca, P, value=k["c"], out=za)
        torch.addcmul(P, ca, R, value=k["c_h1h3"], out=zb)
        zab.div_(den)

    def _workspace(self, N: int, dtype: torch.dtype, device: torch.device) -> dict:
        """Scratch buffers and their row views for ``N`` environments, made once and reused (one
        work array ``Z``, reused by every sub-step).

        Building views costs about as much as an arithmetic op on 4096 floats, so they are made here
        once instead of every step.  Nothing returned by :meth:`_dynamics` aliases these buffers.
        """
        key = (N, dtype, device)
        ws = self._ws_cache.get(key)
        if ws is not None:
            return ws
        S, W = self._S, self._W
        Z = torch.empty((2, W, N), dtype=dtype, device=device)
        za, zb = Z.unbind(0)
        aw = torch.empty((2, N), dtype=dtype, device=device)
        # Gathers that transpose faster than .T.contiguous() on [N, 4] on CPU:
        # x [N, 4] (flat) -> rows [alpha, w_a, s, w_b]; F @ Z rows [s, alpha, w_a, w_b] -> [N, 4] (flat).
        k = torch.arange(N, device=device)
        perm_in = torch.cat([4 * k + 1, 4 * k + 2, 4 * k, 4 * k + 3])
        perm_out = (torch.arange(4, device=device) * N + k[:, None]).reshape(-1)
        ws = dict(head=Z[:, :2], flat=Z.view(2 * W, N), a=za[0], w=za[1],
                  za=za.unbind(0)[2:], zb=zb.unbind(0)[2:], blocks=[Z[:, 2 + i] for i in range(S)],
                  ins=[za[:2 + i] for i in range(1, S)],
                  aw=aw, aw_rows=aw.unbind(0), perm_in=perm_in, perm_out=perm_out,
                  nxt=torch.empty((4, N), dtype=dtype, device=device))
        self._ws_cache[key] = ws
        return ws

    def _integrate(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``n_substeps`` Runge-Kutta steps over one control period; ``x [N, 4]``, ``u [N]`` -> ``[N, 4]``."""
        N = x.shape[0]
        ws = self._workspace(N, x.dtype, x.device)
        h1u = u * self._k["h1"]
        aw, (a_s, w_s) = ws["aw"], ws["aw_rows"]
        stage, accel, n = self._stage, self._accel, self._n
        za, zb, blocks, ins, head, flat = ws["za"], ws["zb"], ws["blocks"], ws["ins"], ws["head"], ws["flat"]
        head.copy_(torch.index_select(x.reshape(-1), 0, ws["perm_in"]).view(2, 2, N))
        for sub in range(n):
            accel(ws["a"], ws["w"], u, h1u, za[0], zb[0], blocks[0])
            for i, (M, zin) in enumerate(zip(stage, ins), start=1):
                torch.mm(M, zin, out=aw)
                accel(a_s, w_s, u, h1u, za[i], zb[i], blocks[i])
            if sub == n - 1:
                new = torch.mm(self._F, flat)                       # rows [s, alpha, w_a, w_b]
                return torch.index_select(new.view(-1), 0, ws["perm_out"]).view(N, 4)
            torch.mm(self._Fnext, flat, out=ws["nxt"])              # next [alpha, w_a, s, w_b]
            head.copy_(ws["nxt"].view(2, 2, N))
        raise AssertionError  # pragma: no cover

    def _dynamics(self, state, action):
        p = self.params
        B = state.shape[:-1]
        if state.shape[-1:] != (4,) or state.dtype != self.dtype_ or action.shape != (*B, 1):
            raise ValueError(
                f"SegwayEnv: observation must have shape [..., 4] and dtype {self.dtype_}, and action the "
                f"shape [..., 1] with the same leading dims; got observation {list(state.shape)} "
                f"{state.dtype} and action {list(action.shape)}")
        u = action.reshape(-1).clamp(-p.u_max, p.u_max)
        x = self._integrate(state.reshape(-1, 4), u)
        if p.wrap_alpha:
            x[:, 1] = wrap_angle(x[:, 1])
        terminated = (x.abs() > self._bounds).any(-1, keepdim=True)
        reward = torch.where(terminated, p.fall_reward, (x * x) @ self._q)
        return x.reshape(*B, 4), reward.reshape(*B, 1), terminated.reshape(*B, 1)

    def cost(self, x: torch.Tensor) -> torch.Tensor:
        """The quadratic part of the reward, ``-x' Q x``, of shape ``[..., 1]``."""
        return (x * x) @ self._q.to(x.dtype)
