"""Losses the learner refuses: keys the block cannot feed, layers and parameters it cannot stack."""
import pytest
import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import SACLoss

from hcgl_torchrl.learners.torchrl_loss import LossLearner, StackingError


class _Cat(nn.Module):
    def forward(self, o, a):
        return torch.cat([o, a], -1)


def _sac(obs_key="observation", trunk=None, **kw):
    trunk = trunk if trunk is not None else MLP(in_features=3, out_features=2, num_cells=[8])
    actor = ProbabilisticActor(TensorDictModule(nn.Sequential(trunk, NormalParamExtractor()), in_keys=[obs_key],
                                                out_keys=["loc", "scale"]),
                               in_keys=["loc", "scale"], distribution_class=TanhNormal)
    q = TensorDictSequential(TensorDictModule(_Cat(), in_keys=[obs_key, "action"], out_keys=["oa"]),
                             TensorDictModule(MLP(in_features=4, out_features=1, num_cells=[8]), in_keys=["oa"],
                                              out_keys=["state_action_value"]))
    return SACLoss(actor, q, target_entropy=-1.0, **kw)


def test_user_built_loss_runs_per_run():
    L = LossLearner(_sac(fixed_alpha=True, alpha_init=0.1), n_runs=3)
    w = L.loss_module.actor_network_params["module", "0", "module", "0", "0", "weight"]
    assert w.shape == (3, 8, 3) and not torch.equal(w[0], w[1])     # own initial weights per run
    assert L.policy(torch.zeros(3, 2, 3)).shape == (3, 2, 1)


def test_key_the_block_cannot_feed_is_named():
    with pytest.raises(KeyError, match=r"reads 'pixels'.*set_keys"):
        LossLearner(_sac("pixels", fixed_alpha=True), n_runs=2)


def test_learned_alpha_shared_by_runs_is_refused():
    with pytest.raises(StackingError, match=r"log_alpha.*fixed_alpha=True"):
        LossLearner(_sac(), n_runs=2)


def test_layer_that_cannot_be_stacked_is_named():
    trunk = nn.Sequential(nn.Linear(3, 8), nn.LayerNorm(8), nn.Linear(8, 2))
    with pytest.raises(StackingError, match=r"actor_network\.module\.0\.module\.0\.1 \(LayerNorm"):
        LossLearner(_sac(trunk=trunk, fixed_alpha=True), n_runs=2)


def test_learned_alpha_is_kept_for_one_run():
    L = LossLearner(_sac(), n_runs=1)
    assert any(p is L.loss_module.log_alpha for g in L.optimizer.param_groups for p in g["params"])
