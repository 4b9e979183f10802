"""Parametric policies and parameter distributions, batched over runs (thesis §3.7, §3.9)."""
from .base import ParametricPolicy, StochasticPolicy
from .black_box import BlackBoxPolicy
from .deterministic import LinearPolicy, ProportionalPolicy
from .distributions import CholeskyGaussianDistribution, DiagonalGaussianDistribution
from .gaussian import (CholeskyGaussianPolicy, ConstantGaussianPolicy, DiagonalGaussianPolicy, GaussianPolicy,
                       LogStdGaussianPolicy, StateStdGaussianPolicy, constant_feature)

__all__ = ["ParametricPolicy", "StochasticPolicy", "GaussianPolicy", "DiagonalGaussianPolicy",
           "StateStdGaussianPolicy", "LogStdGaussianPolicy", "CholeskyGaussianPolicy", "ConstantGaussianPolicy",
           "LinearPolicy", "ProportionalPolicy", "DiagonalGaussianDistribution", "CholeskyGaussianDistribution",
           "BlackBoxPolicy", "constant_feature"]
