"""Flat (non-hierarchical) baselines: one control block on features of the state (thesis §4.3).

``state -> phi (features) -> C -> action``, C rewarded by the environment reward directly and
discounting its episodes with the environment's gamma.  Learners: ``gpomdp`` (Gaussian policy
linear in the features), ``pgpe``, ``rwr``, ``reps`` (deterministic linear policy, parameters drawn
per episode from a diagonal Gaussian).
"""
from __future__ import annotations

from ..blocks import ControlBlock, FunctionBlock
from ..graph import ACTION, REWARD, STATE, ControlGraph

__all__ = ["flat_agent", "LEARNERS"]

LEARNERS = ("gpomdp", "pgpe", "rwr", "reps")


def flat_agent(runs: int = 1, seed: int = 0, *, features, action_dim: int, learner: dict,
               gamma: float = 0.99) -> ControlGraph:
    """Args: ``features``: a feature module ``[..., d] -> [..., n]``; ``learner``: ``{"name": one of
    LEARNERS, "sigma": ..., "fit_every": ..., and "eps" (gpomdp, pgpe, reps) or "beta" (rwr);
    optional "unbiased" (black-box: the weighted fit's unbiased variance estimate, as the original
    code)}``."""
    from ..learners import GPOMDP, PGPE, REPS, RWR, AdaptiveStep
    from ..policies import BlackBoxPolicy, DiagonalGaussianDistribution, DiagonalGaussianPolicy, LinearPolicy

    name = learner.get("name")
    if name not in LEARNERS:
        raise ValueError(f"flat_agent: learner.name must be one of {LEARNERS}, got {name!r}")
    n = int(features.n_features)
    if name == "gpomdp":
        policy = DiagonalGaussianPolicy(n, action_dim, std=learner["sigma"], n_runs=runs, seed=seed)
        algo = GPOMDP(policy, n_episodes=learner["fit_every"], step=AdaptiveStep(learner["eps"]), gamma=gamma)
    else:
        lin = LinearPolicy(n, action_dim, n_runs=runs)
        dist = DiagonalGaussianDistribution([0.0] * lin.n_params, [learner["sigma"]] * lin.n_params, n_runs=runs,
                                            seed=seed, unbiased=bool(learner.get("unbiased", False)))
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
