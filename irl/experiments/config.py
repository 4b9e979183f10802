"""Validation of the ``irl`` config group (conf/irl/*.yaml) before anything runs or is written:
one-line errors naming the key, the value and what is allowed (the style of ``train.check_config``)."""
from __future__ import annotations

import math
from numbers import Number

from ..phase2.gradients import BASELINES

__all__ = ["check_irl_config", "lqr_omega"]


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, Number) and not isinstance(v, bool) and math.isfinite(float(v))


def _need(c: dict, key: str, ok, allowed: str) -> None:
    node = c
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ValueError(f"config key `irl.{key}` is missing: expected {allowed}")
        node = node[part]
    try:
        good = ok(node)
    except (TypeError, ValueError):
        good = False
    if not good:
        raise ValueError(f"config key `irl.{key}` = {node!r} is not allowed: expected {allowed}")


def _common(c: dict, methods) -> None:
    _need(c, "counts", lambda v: isinstance(v, list) and v and all(_is_int(n) and n >= 2 for n in v),
          "a non-empty list of trajectory counts >= 2")
    _need(c, "repetitions", lambda v: _is_int(v) and v >= 1, "a positive int")
    _need(c, "gamma", lambda v: _is_num(v) and 0 < v <= 1, "a number in (0, 1]")
    _need(c, "horizon", lambda v: _is_int(v) and v >= 1, "a positive int")
    _need(c, "methods", lambda v: isinstance(v, list) and v and set(v) <= set(methods),
          f"a non-empty list of {list(methods)}")
    _need(c, "baseline", lambda v: v in BASELINES, f"one of {list(BASELINES)}")
    _need(c, "drop.constant_tol", lambda v: _is_num(v) and v >= 0, "a number >= 0")
    _need(c, "drop.unseen_tol", lambda v: _is_num(v) and v >= 0, "a number >= 0")


def _lqr(c: dict) -> None:
    from .lqr import METHODS

    _common(c, METHODS)
    _need(c, "dims", lambda v: isinstance(v, list) and v and all(_is_int(d) and d >= 1 for d in v),
          "a non-empty list of positive state dimensions")
    lqr_omega(c)
    _need(c, "start", lambda v: v in ("fixed", "uniform"), "fixed or uniform")
    _need(c, "x0", _is_num, "a number")
    _need(c, "start_range", lambda v: _is_num(v) and v > 0, "a positive number")
    for k in ("expert_var", "stochastic_std", "girl_std", "emirl_beta"):
        _need(c, k, lambda v: _is_num(v) and v > 0, "a positive number")
    _need(c, "girl_estimator", lambda v: v in ("gpomdp", "reinforce"), "gpomdp or reinforce")
    _need(c, "map_prior.kappa", lambda v: _is_num(v) and v > 0, "a positive number")
    _need(c, "map_prior.cov", lambda v: _is_num(v) and v > 0, "a positive variance")
    _need(c, "map_prior.mean", _is_num, "a number (the prior mean of every gain)")
    _need(c, "map_prior.dof", lambda v: v is None or (_is_num(v) and v > max(c["dims"])),
          f"null (P + 2) or a number > the number of parameters ({max(c['dims'])})")
    if set(c["methods"]) & {"some_irl_mle", "some_irl_map"}:
        _need(c, "counts", lambda v: min(v) > max(c["dims"]),
              f"counts above the number of policy parameters ({max(c['dims'])}): the MLE / MAP variants fit a "
              f"{max(c['dims'])}-parameter distribution and need more trajectories than parameters")


def _simplex(v, d: int) -> bool:
    return (isinstance(v, list) and len(v) == d and all(_is_num(x) and x >= 0 for x in v)
            and abs(sum(v) - 1) < 1e-9)


def lqr_omega(c: dict) -> dict:
    """``{d: omega* of the d-dimensional LQR}`` for every ``d`` of ``irl.dims``, from ``irl.omega``: null (the
    thesis's, :data:`irl.experiments.lqr.DEFAULT_OMEGA`), a list (the one dimension run: ``irl.omega=[0.4,0.6]``
    with ``irl.dims=[2]``) or a dict keyed ``dim<d>`` (``+irl.omega.dim2=[0.4,0.6]``; a dimension it leaves out
    keeps the thesis's).  Raises a one-line ``ValueError`` naming the key."""
    from .lqr import DEFAULT_OMEGA

    dims, omega = c["dims"], c.get("omega")
    if isinstance(omega, list):
        if len(dims) != 1:
            raise ValueError(f"config key `irl.omega` = {omega!r} is not allowed with irl.dims = {dims}: expected a "
                             f"list only when one dimension runs (add irl.dims=[{len(omega)}]), or omega* per "
                             f"dimension (+irl.omega.dim{len(omega)}=[...])")
        omega = {f"dim{dims[0]}": omega}
    if omega is None:
        omega = {}
    if not isinstance(omega, dict) or set(omega) - {f"dim{d}" for d in dims}:
        raise ValueError(f"config key `irl.omega` = {omega!r} is not allowed: expected null, a list (one dimension "
                         f"run) or a dict keyed dim<d> for d in irl.dims = {dims}")
    out = {}
    for d in dims:
        v = omega.get(f"dim{d}", DEFAULT_OMEGA.get(d))
        key = "omega" if isinstance(c.get("omega"), list) else f"omega.dim{d}"
        if v is None:
            raise ValueError(f"config key `irl.{key}` is missing: expected {d} non-negative weights summing to 1 "
                             f"(there is no default omega* in {d}-D; give +irl.omega.dim{d}=[...])")
        if not _simplex(v, d):
            raise ValueError(f"config key `irl.{key}` = {v!r} is not allowed: expected {d} non-negative weights "
                             f"summing to 1 (a point of the simplex)")
        out[int(d)] = [float(x) for x in v]
    return out


def _nls(c: dict) -> None:
    from .nls import METHODS

    _common(c, METHODS)
    _need(c, "expert_mean", lambda v: isinstance(v, list) and len(v) == 2 and all(map(_is_num, v)), "two numbers")
    for k in ("expert_var", "girl_std"):
        _need(c, k, lambda v: _is_num(v) and v > 0, "a positive number")
    _need(c, "features.n", lambda v: isinstance(v, list) and len(v) == 2 and all(_is_int(n) and n >= 1 for n in v),
          "two positive ints")
    for k in ("low", "high"):
        _need(c, f"features.{k}", lambda v: isinstance(v, list) and len(v) == 2 and all(map(_is_num, v)), "two numbers")
    _need(c, "features.high", lambda v: all(h > lo for h, lo in zip(v, c["features"]["low"])),
          "above features.low in both dimensions")
    _need(c, "features.evaluated_on", lambda v: v in ("state", "next"), "state or next")
    for k in ("hessian", "curvature"):
        _need(c, f"constraints.{k}.eps", lambda v: _is_num(v) and v > 0, "a positive number")
    _need(c, "constraints.on_infeasible", lambda v: v in ("relax", "skip", "raise"), "relax, skip or raise")
    _need(c, "constraints.relax_fraction", lambda v: _is_num(v) and 0 < v <= 1, "a number in (0, 1]")
    _need(c, "env.coupling", _is_num, "a number")
    _need(c, "env.shared_noise", lambda v: isinstance(v, bool), "true or false")
    _need(c, "env.noise_std", lambda v: _is_num(v) and v >= 0, "a number >= 0")
    for k in ("low", "high"):
        _need(c, f"imitator.{k}", lambda v: isinstance(v, list) and len(v) == 2 and all(map(_is_num, v)), "two numbers")
    _need(c, "imitator.n", lambda v: isinstance(v, list) and len(v) == 2 and all(_is_int(n) and n >= 2 for n in v),
          "two ints >= 2 (grid points per gain)")
    _need(c, "imitator.rollouts", lambda v: _is_int(v) and v >= 1, "a positive int")


def check_irl_config(c: dict) -> None:
    """Raise ``ValueError`` naming the first bad key of the ``irl`` group ``c`` (a plain dict)."""
    _need(c, "experiment", lambda v: v in ("lqr", "nls"), "lqr or nls")
    (_lqr if c["experiment"] == "lqr" else _nls)(c)
