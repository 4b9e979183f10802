"""runtime.evaluate: the episodes behind a checkpoint's J and L, on the tiny env whose episodes are
known in advance.

Action 1 every step, terminated once x' >= 5, reward x', gamma 1: an environment starting at x0
plays episodes of length 5 - x0 with return (x0 + 1) + ... + 5, one after the other.  Run 0 starts at
[0, 3, 2]: lengths 5 / 2 / 3, returns 15 / 9 / 12.  Its first 5 episodes in start order are those
starting at step 0 (envs 0, 1, 2), step 2 (env 1) and step 3 (env 2): lengths [5, 2, 3, 2, 3],
returns [15, 9, 12, 9, 12].  Run 1 starts at [4, 4, 4]: every episode lasts 1 step, return 5.

``--fresh-envs`` (ship big): one episode per fresh environment, J and L per run, against a
straight-line agent whose episodes are worked out in closed form.  With the rudder at 0 and the
turning rate starting at 0 the ship keeps its start heading ``th`` (from +y, ``x += v dt sin th``,
``y += v dt cos th`` per sub-step of ``v dt = 0.6`` m, 3 sub-steps per control step).  It leaves the
field at the first sub-step ``j`` where a coordinate passes 0 or 1000, so the episode lasts
``ceil(j / 3)`` control steps and J = -100 whatever its length (``-sum_{t < L-1} 0.99^t - 100 *
0.99^(L-1)``); if the line first crosses the gate (350, 400)-(450, 400), the episode ends at the step
holding that sub-step with J = ``-(1 - 0.99^(L-1)) / 0.01`` (-1 per step, 0 at the gate).
"""
import json
import math

import pytest
import torch

from envs import ShipSteeringEnv
from hcgl_torchrl import ACTION, STATE, ControlBlock, ControlGraph
from hcgl_torchrl.runtime.evaluate import describe_episodes, evaluate_checkpoint, fresh_env, main, over_runs
from hcgl_torchrl.runtime.outputs import CheckpointError, RunDir


class One(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.in_dim, self.out_dim = 1, 1
        self.register_buffer("device_tag", torch.zeros(0))

    def forward(self, x):
        return torch.ones_like(x)


_TINY = {}


def tiny_run_env(batch_size, seed):
    """The run's env factory (config.yaml names it): the tiny env of the module docstring."""
    env = _TINY["cls"]([[0.0, 3.0, 2.0], [4.0, 4.0, 4.0]], terminate_at=5.0)
    env.gamma = 1.0
    return env


def one_agent(runs, seed):
    g = ControlGraph()
    g.add("C", ControlBlock(One()))
    g.data(STATE, "C").data("C", ACTION)
    return g


def ship_big_env(batch_size, seed):
    return ShipSteeringEnv(list(batch_size), preset="big", seed=0, dtype=torch.float64)


def zero_rudder_agent(runs, seed):
    g = ControlGraph()
    g.add("C", ControlBlock(ZeroRudder()))
    g.data(STATE, "C").data("C", ACTION)
    return g


def _save_run(run_dir, env_target, agent_target, runs, envs, epoch):
    """A run directory as train.py leaves it: config.yaml and a checkpoint of ``epoch``."""
    import hcgl_torchrl.train as train
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf, open_dict

    with initialize_config_dir(config_dir=str(train.CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["name=tiny", f"runs={runs}", f"envs_per_run={envs}",
                                                        "gamma=1.0", "trainer.steps_per_batch=2"])
    with open_dict(cfg):
        cfg.env = {"_target_": f"{__name__}.{env_target}"}
        cfg.agent = {"_target_": f"{__name__}.{agent_target}"}
    env, agent = train.build(cfg)
    out = RunDir(run_dir)
    out.save_checkpoint(train.checkpoint_content(cfg, epoch, [], env, agent, 0, 0.0, 0.0))
    out.write_text("config.yaml", OmegaConf.to_yaml(cfg))
    return run_dir


def _run_dir(tmp_path, tiny_env, epoch=3):
    _TINY["cls"] = tiny_env
    return _save_run(tmp_path, "tiny_run_env", "one_agent", 2, 3, epoch)


def test_describe_episodes_by_hand():
    d = describe_episodes([15, 9, 12, 9, 12], [5, 2, 3, 2, 3], horizon=5)
    assert d == {"episodes": 5, "J": 57 / 5, "L": 3.0, "L_quartiles": [2, 3, 3], "at_horizon": 1,
                 "share_at_horizon": 0.2, "L_of_the_others": 2.5}
    assert "at_horizon" not in describe_episodes([1.0], [4], horizon=None)
    with pytest.raises(ValueError, match="as many returns as lengths"):
        describe_episodes([1.0, 2.0], [3], horizon=None)


def test_evaluate_checkpoint_by_hand(tmp_path, tiny_env):
    res = evaluate_checkpoint(_run_dir(tmp_path, tiny_env), epoch=3, episodes=5, horizon=5)
    assert [r["run"] for r in res] == [0, 1] and all(r["epoch"] == 3 for r in res)
    assert res[0]["J"] == pytest.approx(57 / 5) and res[0]["L"] == 3.0
    assert res[0]["L_quartiles"] == [2, 3, 3] and res[0]["at_horizon"] == 1 and res[0]["L_of_the_others"] == 2.5
    assert res[1]["J"] == pytest.approx(5.0) and res[1]["L"] == 1.0 and res[1]["at_horizon"] == 0


def test_cli_and_bad_epoch(tmp_path, tiny_env, capsys):
    d = _run_dir(tmp_path, tiny_env)
    main([str(d), "--episodes", "3", "--horizon", "5", "--out", str(tmp_path / "dist.json")])  # the last checkpoint
    out = json.loads((tmp_path / "dist.json").read_text())
    res = out["runs"]
    assert out["L_mean"] == pytest.approx((10 / 3 + 1) / 2) and out["J_std"] == pytest.approx(7 / 2 ** 0.5)
    assert res[0]["L"] == pytest.approx(10 / 3) and res[0]["J"] == pytest.approx(12.0)   # envs 0, 1, 2 at step 0
    assert json.loads(capsys.readouterr().out) == out
    with pytest.raises(CheckpointError, match="no checkpoint at .*epoch_0007.pt .*epoch_0003.pt"):
        evaluate_checkpoint(d, epoch=7)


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


def test_fresh_envs_first_episodes_against_straight_lines(tmp_path):
    R, E, seed = 2, 6, 13        # seed 13: 3 of the 12 lines cross the gate
    _save_run(tmp_path, "ship_big_env", "zero_rudder_agent", R, 3, epoch=4)
    # the start states the fresh environment will draw (same constructor, same seed)
    starts = ShipSteeringEnv([R, E], preset="big", seed=seed, dtype=torch.float64).reset()["observation"]
    hand = [[_hand(starts[r, e]) for e in range(E)] for r in range(R)]
    assert sum(h[0] > -100 for row in hand for h in row) == 3           # both kinds of episode end
    assert any(h[1] < 100 for row in hand for h in row) and any(h[1] > 300 for row in hand for h in row)

    res = evaluate_checkpoint(tmp_path, fresh_envs=E, seed=seed, steps_per_batch=100)

    assert [r["epoch"] for r in res] == [4, 4] and [r["episodes"] for r in res] == [E, E]
    for r in range(R):
        assert res[r]["J"] == pytest.approx(sum(h[0] for h in hand[r]) / E, abs=1e-9)
        assert res[r]["L"] == pytest.approx(sum(h[1] for h in hand[r]) / E, abs=1e-12)
    s = over_runs(res)
    assert s["J_mean"] == pytest.approx((res[0]["J"] + res[1]["J"]) / 2)
    assert s["L_std"] == pytest.approx(abs(res[0]["L"] - res[1]["L"]) / 2 ** 0.5)


@pytest.mark.parametrize("envs", [0, -3, 2.5, True])
def test_fresh_env_bad_envs(envs):
    with pytest.raises(ValueError, match="envs must be a positive int"):
        fresh_env(ShipSteeringEnv([2, 3], preset="big"), envs, seed=0)
