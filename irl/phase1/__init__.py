"""Phase 1 of SOME-IRL, distribution matching (thesis §5.2): each trajectory's policy parameters and
the experts' parameter distribution ``p(theta | rho)``, by MLE (§5.2.1) or MAP (§5.2.2, Algorithm 2),
optionally followed by a PCA projection of the parameters (§5.2.3, Property 2)."""
from .map import MAPResult, NormalWishartPrior, map_params
from .mle import SINGULAR, fit_gaussian, mle_params, normal_equations, rank_deficient
from .pca import PCA

__all__ = ["SINGULAR", "normal_equations", "rank_deficient", "mle_params", "fit_gaussian", "NormalWishartPrior",
           "MAPResult", "map_params", "PCA"]
