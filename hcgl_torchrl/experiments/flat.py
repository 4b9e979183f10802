"""Flat (non-hierarchical) baselines: one control block on features of the state (thesis §4.3).

``state -> phi (features) -> C -> action``, C rewarded by the environment reward directly and
discounting its episodes with the environment's gamma.  Learners: ``gpomdp`` (Gaussian policy
linear in the features), ``pgpe``, ``rwr``, ``reps`` (deterministic linear policy, parameters drawn
per episode from a diagonal Gaussian).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..blocks import ControlBlock, FunctionBlock
from ..config.fields import ConfigError, coerce, setting
from ..graph import ACTION, REWARD, STATE, ControlGraph

__all__ = ["flat_agent", "FlatLearner", "LEARNERS"]

LEARNERS = ("gpomdp", "pgpe", "rwr", "reps")


@dataclass
class FlatLearner:
    """The flat baselines' learner (the ``learner`` group, ``learner=gpomdp|pgpe|rwr|reps``): each
    conf/learner/<name>.yaml holds that learner's settings for ship steering."""
    name: str = setting(choices=LEARNERS, help="the learner (conf/learner/<name>.yaml)")
    sigma: float = setting(gt=0, help="initial std of the Gaussian policy (gpomdp) or of the parameter "
                                      "distribution (pgpe, rwr, reps)")
    fit_every: int = setting(ge=1, help="update every this many episodes")
    eps: float | None = setting(None, gt=0, help="adaptive step bound of §3.9.1 (gpomdp, pgpe) or REPS's KL bound")
    beta: float | None = setting(None, gt=0, help="RWR: temperature of the exponential transform")
    unbiased: bool = setting(False, help="black-box learners: the weighted fit's unbiased variance estimate "
                                         "(as the original code); false: plain weighted ML")

    def __post_init__(self):
        need = "beta" if self.name == "rwr" else "eps"
        if self.name in LEARNERS and getattr(self, need) is None:
            raise ConfigError(f"learner.{need}", f"config key `learner.{need}` is missing: learner {self.name} "
                                                 f"needs it (a positive number)")


def flat_agent(runs: int = 1, seed: int = 0, *, features, action_dim: int, learner: FlatLearner | dict,
               gamma: float = 0.99) -> ControlGraph:
    """Args: ``features``: a feature module ``[..., d] -> [..., n]``; ``learner``: :class:`FlatLearner`
    or a dict of its fields (``name``, ``sigma``, ``fit_every``, and ``eps`` (gpomdp, pgpe, reps) or
    ``beta`` (rwr); ``unbiased``), unknown keys failing by name."""
    from ..learners import GPOMDP, PGPE, REPS, RWR, AdaptiveStep
    from ..policies import BlackBoxPolicy, DiagonalGaussianDistribution, DiagonalGaussianPolicy, LinearPolicy

    lr = coerce(FlatLearner, learner, "learner")
    name = lr.name
    learner = {"sigma": lr.sigma, "fit_every": lr.fit_every, "eps": lr.eps, "beta": lr.beta}
    n = int(features.n_features)
    if name == "gpomdp":
        policy = DiagonalGaussianPolicy(n, action_dim, std=learner["sigma"], n_runs=runs, seed=seed)
        algo = GPOMDP(policy, n_episodes=learner["fit_every"], step=AdaptiveStep(learner["eps"]), gamma=gamma)
    else:
        lin = LinearPolicy(n, action_dim, n_runs=runs)
        dist = DiagonalGaussianDistribution([0.0] * lin.n_params, [learner["sigma"]] * lin.n_params, n_runs=runs,
                                            seed=seed, unbiased=lr.unbiased)
        policy = BlackBoxPolicy(lin, dist)
        if name == "pgpe":
            algo = PGPE(dist, n_episodes=learner["fit_every"], step=AdaptiveStep(learner["eps"]), gamma=gamma)
        elif name == "rwr":
            algo = RWR(dist, n_episodes=learner["fit_every"], beta=learner["beta"], gamma=gamma)
        else:
            algo = REPS(dist, n_episodes=learner["fit_every"], eps=learner["eps"], gamma=gamma)
    g = ControlGraph()
    g.add("phi", FunctionBlock(features))
    g.add("C", ControlBlock(policy, learner=algo, gamma=gamma))
    g.data(STATE, "phi").data("phi", "C").data("C", ACTION).reward(REWARD, "C")
    return g
