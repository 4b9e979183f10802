"""Boltzmann and epsilon-greedy sample with the thesis's probabilities (chi-square); schedules by hand."""
import pytest
import torch
from scipy import stats
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from hcgl_torchrl.value import (BoltzmannModule, Constant, EpsilonGreedyModule, Linear, Power, QPolicy, StackedMLP,
                                StepDecay)

Q = torch.tensor([1.0, 2.0, 0.5, -1.0])
N = 20_000


def counts(actions, n=4):
    return torch.bincount(actions.reshape(-1), minlength=n).double().numpy()


def test_boltzmann_matches_softmax_at_fixed_temperature():
    tau = 0.7
    m = BoltzmannModule(Constant(value=tau), seed=1)
    a = m.select(Q.expand(N, 4))
    q = Q.double()
    p = torch.exp(q / tau) / torch.exp(q / tau).sum()          # thesis §3.7, written out
    assert stats.chisquare(counts(a), N * p.numpy()).pvalue > 1e-3


def test_boltzmann_temperature_is_per_run_from_its_schedule():
    m = BoltzmannModule(Power(scale=1.0, exponent=0.2), n_runs=2, seed=2)   # tau(t) = t^(-1/5)
    m.step(torch.tensor([1, 32]))                                            # tau = 1 and 0.5
    torch.testing.assert_close(m.value(), torch.tensor([1.0, 0.5]))
    a = m.select(Q.expand(2, N, 4))
    for r, tau in enumerate([1.0, 0.5]):
        p = torch.softmax(Q.double() / tau, -1).numpy()
        assert stats.chisquare(counts(a[r]), N * p).pvalue > 1e-3


def test_epsilon_greedy_probabilities():
    eps = 0.3
    m = EpsilonGreedyModule(Constant(value=eps), seed=3)
    a = m.select(Q.expand(N, 4))
    p = torch.full((4,), eps / 4, dtype=torch.float64)
    p[1] += 1 - eps                                                          # thesis §3.7
    assert stats.chisquare(counts(a), N * p.numpy()).pvalue > 1e-3


@pytest.mark.parametrize("cls", [BoltzmannModule, EpsilonGreedyModule])
def test_deterministic_exploration_type_is_greedy_and_draws_are_seeded(cls):
    m = cls(Constant(value=0.5), seed=4)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert (m.select(Q.expand(100, 4)) == 1).all()
    a1 = m.select(Q.expand(50, 4))
    m2 = cls(Constant(value=0.5), seed=4)
    assert torch.equal(a1, m2.select(Q.expand(50, 4)))
    m2.load_state_dict(m.state_dict())                                      # generator state travels
    assert torch.equal(m.select(Q.expand(50, 4)), m2.select(Q.expand(50, 4)))


def test_schedules_by_hand():
    t = torch.tensor([0, 1, 32, 243])
    torch.testing.assert_close(Power(scale=1.0, exponent=0.2)(t), torch.tensor([1.0, 1.0, 0.5, 1 / 3]))
    torch.testing.assert_close(Linear(start=1.0, end=0.1, steps=10)(torch.tensor([0, 5, 10, 20])),
                               torch.tensor([1.0, 0.55, 0.1, 0.1]))
    sd = StepDecay(value=0.1, factor=1.01, every=50, delay=3200, unit="episodes")
    torch.testing.assert_close(sd(torch.tensor([0, 3200, 3249, 3250, 3400])),
                               torch.tensor([0.1, 0.1, 0.1, 0.1 / 1.01, 0.1 / 1.01 ** 4]))
    with pytest.raises(ValueError, match="unit"):
        Constant(unit="steps")


def test_policy_module_shapes_and_torchrl_form():
    R, E = 2, 3
    net = StackedMLP(R, 4, 9, (8,), seed=0)
    pol = QPolicy(net, 9, BoltzmannModule(Constant(value=1.0), n_runs=R))
    x = torch.randn(R, E, 4)
    a = pol(x)
    assert a.shape == (R, E, 1) and a.dtype == torch.float32 and ((a >= 0) & (a < 9)).all()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        torch.testing.assert_close(pol(x)[..., 0], net(x).argmax(-1).float())
        td = pol.td_module()(TensorDict({"observation": x}, [R, E]))
    assert isinstance(pol.td_module(), TensorDictSequential)
    assert torch.equal(td["action"], net(x).argmax(-1)) and td["action_value"].shape == (R, E, 9)
    with torch.no_grad():
        torch.testing.assert_close(td["chosen_action_value"][..., 0], net(x).max(-1).values)
