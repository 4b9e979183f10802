"""``first_episode_eval`` (ship big): one episode per fresh environment, J and L per run, against a
straight-line agent whose episodes are worked out in closed form.

With the rudder at 0 and the turning rate starting at 0 the ship keeps its start heading ``th``
(from +y, ``x += v dt sin th``, ``y += v dt cos th`` per sub-step of ``v dt = 0.6`` m, 3 sub-steps
per control step).  It leaves the field at the first sub-step ``j`` where a coordinate passes 0 or
1000, so the episode lasts ``ceil(j / 3)`` control steps and J = -100 whatever its length
(``-sum_{t < L-1} 0.99^t - 100 * 0.99^(L-1)``); if the line first crosses the gate
(350, 400)-(450, 400), the episode ends at the step holding that sub-step with J =
``-(1 - 0.99^(L-1)) / 0.01`` (-1 per step, 0 at the gate).
"""
import math

import pytest
import torch

from envs import ShipSteeringEnv
from hcgl_torchrl import ACTION, STATE, ControlBlock, ControlGraph
from hcgl_torchrl.experiments.ship_steering_big import first_episode_eval
from hcgl_torchrl.runtime.outputs import RunDir

VDT, N_SUB, LO, HI = 0.6, 3, 0.0, 1000.0


class ZeroRudder(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.in_dim, self.out_dim = 4, 1
        self.register_buffer("device_tag", torch.zeros(0))  # lets the collector read the policy's device

    def forward(self, x):
        return torch.zeros(*x.shape[:-1], 1, dtype=x.dtype)


def _hand(start):
    """(J, L) of the straight-line episode from ``start = (x, y, th, 0)``, worked out in closed form."""
    x0, y0, th = (float(v) for v in start[:3])
    dx, dy = VDT * math.sin(th), VDT * math.cos(th)

    def first_past(p0, d):  # first sub-step j >= 1 with p0 + j d outside [LO, HI]
        if d > 0:
            return math.floor((HI - p0) / d) + 1
        if d < 0:
            return math.floor((p0 - LO) / -d) + 1
        return math.inf

    j_out = min(first_past(x0, dx), first_past(y0, dy))
    j_gate = math.inf
    if dy != 0:
        s = (400.0 - y0) / dy               # sub-steps (fractional) to the gate's line
        if s > 0 and 350.0 <= x0 + s * dx <= 450.0:
            j_gate = math.ceil(s)            # the motion j-1 -> j crosses it
    L_out, L_gate = math.ceil(j_out / N_SUB), math.ceil(j_gate / N_SUB) if j_gate < math.inf else math.inf
    if L_gate < L_out:                       # leaving the field takes precedence within one step
        return -(1 - 0.99 ** (L_gate - 1)) / 0.01, L_gate
    return -100.0, L_out


def test_first_episode_eval_against_straight_lines(tmp_path):
    R, E, seed = 2, 6, 13        # seed 13: 3 of the 12 lines cross the gate
    env = ShipSteeringEnv([R, 3], preset="big", seed=0, dtype=torch.float64)
    g = ControlGraph()
    g.add("C", ControlBlock(ZeroRudder()))
    g.data(STATE, "C").data("C", ACTION)
    RunDir(tmp_path).save_checkpoint({"epoch": 4, "agent": g.compile(env=env), "env": env, "history": [],
                                      "env_steps": 0, "wall_s": 0.0})
    # the start states first_episode_eval's environment will draw (same constructor, same seed)
    starts = ShipSteeringEnv([R, E], preset="big", seed=seed, dtype=torch.float64).reset()["observation"]
    hand = [[_hand(starts[r, e]) for e in range(E)] for r in range(R)]
    assert sum(h[0] > -100 for row in hand for h in row) == 3           # both kinds of episode end
    assert any(h[1] < 100 for row in hand for h in row) and any(h[1] > 300 for row in hand for h in row)

    res = first_episode_eval(tmp_path, envs=E, seed=seed)

    assert res["epoch"] == 4 and res["envs"] == E
    for r in range(R):
        assert res["J"][r] == pytest.approx(sum(h[0] for h in hand[r]) / E, abs=1e-9)
        assert res["L"][r] == pytest.approx(sum(h[1] for h in hand[r]) / E, abs=1e-12)
    assert res["J_mean"] == pytest.approx(sum(res["J"]) / R) and res["L_std"] == pytest.approx(
        float(torch.tensor(res["L"]).std()))


@pytest.mark.parametrize("envs", [0, -3, 2.5, True])
def test_first_episode_eval_bad_envs(envs, tmp_path):
    with pytest.raises(ValueError, match="envs must be a positive int"):
        first_episode_eval(tmp_path, envs=envs)
