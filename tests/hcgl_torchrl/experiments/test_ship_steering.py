"""The ship-steering HCGL agent's settings (thesis §4.3.1, Fig. 4.1)."""
import pytest

from hcgl_torchrl.experiments.ship_steering import hcgl_agent


@pytest.mark.parametrize("mode", ["discounted", "episode_discounted"])
def test_high_reward_mode_reaches_the_accumulator(mode):
    g = hcgl_agent(runs=2, high={"reward": mode, "fit_every": 80})
    acc = g.blocks["R_gamma"]
    assert acc.mode == mode and acc.gamma == pytest.approx(0.99)
    assert g.blocks["C_H"].learner.n_episodes == 80


def test_bad_high_reward_names_the_key():
    with pytest.raises(ValueError, match=r"`agent\.high\.reward` = 'mean' is not allowed: expected one of discounted, episode_discounted"):
        hcgl_agent(high={"reward": "mean"})
