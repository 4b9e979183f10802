"""The fast paths of CSI and SCIRL against the direct, written-out computations they replace.

* :class:`~irl.baselines.common.StepMatrix` (kept by its nonzeros or with a contiguous transpose) against
  the dense products ``X @ v`` and ``X.T @ c``;
* CSI's one-block heuristic for state-only features against the paper's regression written out: every
  expert sample and every ``(s_i, a, r_min)`` sample for ``a != a_i`` stacked into one design matrix
  (features at the bin centre of ``a``), ridge normal equations on it;
* both classifiers against :func:`large_margin` driven by the dense score and subgradient formulas.
Small random cases (a few hundred steps), equal to round-off (1e-10 relative)."""
import torch

from irl.baselines import ActionBins, csi, large_margin, scirl, step_data
from irl.baselines.common import StepMatrix
from irl.baselines.scirl import mc_feature_expectations
from irl.data import Demonstrations
from irl.features import StateFeatures

G = 0.95
BINS = ActionBins(-1.0, 1.0, 4)


class Tiles(torch.nn.Module):
    """One-hot of a 4 x 4 grid cell over [0, 1]^2 (mostly-zero features, like the ship's tiles)."""
    n_features = 16

    def forward(self, x):
        c = (x[..., :2].clamp(0, 0.999) * 4).floor().long()
        return torch.nn.functional.one_hot(c[..., 0] * 4 + c[..., 1], 16).to(torch.float64)


class Dense(torch.nn.Module):
    """Smooth dense state features (every entry nonzero), for the classifier."""
    n_features = 4

    def forward(self, x):
        return torch.cat([torch.ones_like(x[..., :1]), torch.sin(3 * x), torch.cos(2 * x[..., :1])], -1)


def random_demos(N=12, T=20, seed=0):
    g = torch.Generator().manual_seed(seed)
    # slow random walks: each trajectory crosses few grid cells, so its feature expectations stay mostly zero
    x = torch.rand(N, 1, 2, dtype=torch.float64, generator=g) + 0.02 * torch.randn(
        N, T + 1, 2, dtype=torch.float64, generator=g).cumsum(1)
    # actions follow the state (learnable labels) with some noise
    u = (2 * (x[:, :-1, :1] % 1.0) - 1 + 0.1 * torch.randn(N, T, 1, dtype=torch.float64, generator=g)).clamp(-1, 1)
    lengths = torch.randint(5, T + 1, (N,), generator=g)
    mask = torch.arange(T).unsqueeze(0) < lengths.unsqueeze(1)
    return Demonstrations(x[:, :-1], u, x[:, 1:], mask), lengths % 2 == 0


def rel(a, b):
    return float((a - b).abs().max() / b.abs().max())


def test_step_matrix_sparse_and_dense_products():
    g = torch.Generator().manual_seed(1)
    for density, sparse in ((0.05, True), (0.9, False)):
        X = torch.randn(300, 40, dtype=torch.float64, generator=g)
        X = X * (torch.rand(300, 40, generator=g) < density)
        S = StepMatrix(X)
        assert S.sparse is sparse
        for tail in ((), (3,)):                              # vectors and [., A] blocks
            v = torch.randn((40,) + tail, dtype=torch.float64, generator=g)
            c = torch.randn((300,) + tail, dtype=torch.float64, generator=g)
            assert rel(S.matvec(v), X @ v) < 1e-12
            assert rel(S.rmatvec(c), X.T @ c) < 1e-12


def test_csi_one_block_heuristic_equals_the_written_out_regression():
    demos, term = random_demos()
    data = step_data(demos, BINS, term)
    feats = StateFeatures(Tiles())
    ridge = 1e-5
    res = csi(data, Dense(), feats, BINS, G, lam=0.1, iterations=60, ridge=ridge)
    # the classifier, by the dense formulas
    F_s = Dense()(data.x)
    oh = lambda a: torch.nn.functional.one_hot(a, BINS.n).to(torch.float64)  # noqa: E731
    w, obj, _ = large_margin(lambda w: F_s @ w, lambda a: F_s.T @ (oh(a) - oh(data.label)), data.label,
                             (4, BINS.n), 0.1, 60)
    assert res.accuracy > 0.4                                # a nonzero classifier (4 bins)
    assert rel(res.w, w) < 1e-10 and abs(res.objective - obj) <= 1e-10 * abs(obj)
    # the regression on all M A samples, stacked
    rows, y = [feats(data.x, data.u, data.x_next)], [res.r_hat]
    for i in range(data.n_steps):
        for a in range(BINS.n):
            if a != int(data.label[i]):
                u_a = BINS.centers[a].view(1, 1)
                rows.append(feats(data.x[i:i + 1], u_a, data.x_next[i:i + 1]))
                y.append(torch.tensor([res.r_min], dtype=torch.float64))
    X, y = torch.cat(rows), torch.cat(y)
    assert X.shape[0] == data.n_steps * BINS.n
    omega = torch.linalg.solve(X.T @ X + ridge * torch.eye(16, dtype=torch.float64), X.T @ y)
    assert rel(res.omega, omega) < 1e-10


def test_scirl_sparse_products_equal_the_dense_classifier():
    demos, term = random_demos(seed=2)
    data = step_data(demos, BINS, term)
    feats = StateFeatures(Tiles())
    res = scirl(data, feats, BINS, G, lam=1e-2, iterations=80)
    mu = mc_feature_expectations(feats(data.x, data.u, data.x_next), data, G)
    assert StepMatrix(mu).sparse                             # the path under test
    lab = data.label
    coef = torch.full((data.n_steps, BINS.n), G, dtype=torch.float64).scatter_(1, lab.unsqueeze(1), 1.0)
    theta, obj, _ = large_margin(lambda th: (mu @ th).unsqueeze(1) * coef,
                                 lambda a: mu.T @ (coef.gather(1, a.unsqueeze(1))[:, 0] - 1.0), lab, (16,), 1e-2, 80)
    assert rel(res.omega, theta) < 1e-10 and abs(res.objective - obj) <= 1e-10 * abs(obj)
