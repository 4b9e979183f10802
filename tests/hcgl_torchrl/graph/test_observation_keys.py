"""Observation layout (hcgl_torchrl.graph.observation): custom, nested and list observation keys,
EnvKey sources (a [C, H, W] entry into a conv FunctionBlock), their diagrams, and the errors.

The counter env (graph_env_helpers) writes known values into every entry, so each block output is
checked against the entry it must come from, at the step it must come from."""
import gymnasium as gym
import numpy as np
import pytest
import torch
from graph_env_helpers import CounterEnv
from torchrl.envs import GymWrapper

from hcgl_torchrl import ACTION, STATE, ControlGraph, EnvKey, FunctionBlock
from hcgl_torchrl.graph import ObservationKeyError, ShapeMismatchError

STATE_KEY = ("hcgl", "env", "state")


def probe(src=STATE, fn=None, **kw):
    """phi = fn(src) (default: identity), action 0."""
    g = ControlGraph()
    g.add("phi", FunctionBlock(fn or (lambda x: x), **kw))
    g.add("pi", FunctionBlock(lambda x: 0 * x[..., :1]))
    return g.data(src, "phi").data("phi", "pi").data("pi", ACTION)


def test_custom_observation_key():
    env = CounterEnv((3,), obs_key="obs")
    pol = probe().compile(env=env, observation_key="obs")
    assert pol.state_key == "obs" and pol.state_interface is None   # a vector entry is read as it is
    td = pol.wrap_env(env).rollout(3, pol, break_when_any_done=False)
    torch.testing.assert_close(td["hcgl", "phi", "out"], td["obs"])
    assert td["obs"][0, 2, :, 1].tolist() == [0, 1, 0]               # sub-env 2: h = 2, reset after t = 1
    with pytest.raises(ObservationKeyError) as err:
        probe().compile(env=env)
    msg = str(err.value)
    assert "'observation' is not an observation entry" in msg and "['obs']" in msg
    assert "observation_key=" in msg and "\n" not in msg


def test_nested_key_and_missing_keys_listed_as_tuples():
    env = CounterEnv((2,), extras=True)
    pol = probe().compile(env=env, observation_key=("agent", "pos"))
    td = pol.wrap_env(env).rollout(3, pol, break_when_any_done=False)
    x = td["hcgl", "phi", "out"]
    assert x[0, 1, :, 0].tolist() == [1, 1, 1] and x[0, 1, :, 1].tolist() == [0, 10, 20]   # [i, 10 t], h = 3
    with pytest.raises(ObservationKeyError) as err:
        probe().compile(env=env, observation_key=("agent", "vel"))
    assert "('agent', 'pos')" in str(err.value) and "'pixels'" in str(err.value)
    with pytest.raises(ObservationKeyError, match=r"EnvKey\('pix'\).*\('agent', 'pos'\).*use EnvKey"):
        probe(EnvKey("pix")).compile(env=env)


def test_list_of_keys_concatenated_in_list_order_with_trailing_dims_flattened():
    env = CounterEnv((2,), extras=True)
    pol = probe().compile(env=env, observation_key=["velocity", "position", "pixels"])
    assert pol.state_key == STATE_KEY and pol.state_dim == 1 + 2 + 18
    td = pol.wrap_env(env).rollout(3, pol, break_when_any_done=False)
    x = td["hcgl", "phi", "out"]
    for t in range(3):                    # sub-env 0 (h = 2): t = 0, 1, then reset to 0
        s = [0, 1, 0][t]
        assert x[0, 0, t].tolist() == [100 + s, 0, s] + [0 + s] * 18
    assert torch.equal(x[..., 3:], td["pixels"].flatten(-3))
    assert "0. state interface x <- concatenation of ['velocity', 'position', 'pixels'] (size 21)" in pol.describe()


def test_gymnasium_dict_observation_with_a_list_key():
    class DictEnv(gym.Env):
        observation_space = gym.spaces.Dict({"position": gym.spaces.Box(-1e3, 1e3, (2,), np.float32),
                                             "velocity": gym.spaces.Box(-1e3, 1e3, (1,), np.float32)})
        action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

        def _obs(self):
            return {"position": np.array([1.0 + self.t, 2.0], np.float32),
                    "velocity": np.array([30.0 + self.t], np.float32)}

        def reset(self, seed=None, options=None):
            super().reset(seed=seed)
            self.t = 0
            return self._obs(), {}

        def step(self, action):
            self.t += 1
            return self._obs(), 0.0, self.t >= 5, False, {}

    env = GymWrapper(DictEnv())
    assert sorted(env.observation_spec.keys()) == ["position", "velocity"]   # TorchRL's names: the dict keys
    pol = probe().compile(env=env, observation_key=["velocity", "position"])
    td = pol.wrap_env(env).rollout(3, pol)
    assert td["hcgl", "phi", "out"][0, 0].tolist() == [[30, 1, 2], [31, 2, 2], [32, 3, 2]]


class SumConv(torch.nn.Module):
    """A torch.nn.Conv2d (all-ones 3x3 kernel over 2 channels: the sum of the image) applied to
    ``[*B, C, H, W]`` by flattening the leading dims, as blocks are called on ``[R, E]`` batches."""

    def __init__(self):
        super().__init__()
        self.conv = torch.nn.Conv2d(2, 1, 3, bias=False)
        torch.nn.init.ones_(self.conv.weight)

    def forward(self, x):
        return self.conv(x.flatten(0, -4)).flatten(-3).unflatten(0, x.shape[:-3])


def test_envkey_pixels_into_a_conv_block_read_at_the_current_step():
    env = CounterEnv((3,), extras=True)
    g = probe(EnvKey("pixels"), SumConv())
    g.add("pos", FunctionBlock(lambda p: p[..., 1:] / 10)).data(EnvKey(("agent", "pos")), "pos")
    pol = g.compile(env=env)
    assert pol.dims[EnvKey("pixels")] == (2, 3, 3) and pol.dims["phi"] == 1
    td = pol.wrap_env(env).rollout(4, pol, break_when_any_done=False)
    # pixels = i + t everywhere: sum = 18 (i + t) with t the step of the cycle (step_mdp carried it)
    i = torch.arange(3.0).reshape(1, 3, 1)
    t = torch.tensor([[0, 1, 0, 1], [0, 1, 2, 0], [0, 1, 0, 1]], dtype=torch.float32).unsqueeze(0)
    torch.testing.assert_close(td["hcgl", "phi", "out"][..., 0], 18 * (i + t))
    torch.testing.assert_close(td["hcgl", "pos", "out"][..., 0], t)
    # diagrams and the text report show the env entries
    assert 'envkey_pixels(["pixels"])' in pol.to_mermaid() and "envkey_agent_pos --> b_pos" in pol.to_mermaid()
    assert 'envkey_agent_pos [label="agent.pos", shape=ellipse];' in pol.to_dot()
    assert "EnvKey('pixels') phi            [2, 3, 3]" in pol.describe()


def test_envkey_shape_errors_name_the_fix():
    env = CounterEnv((2,), extras=True)
    with pytest.raises(ShapeMismatchError, match=r"torchrl\.modules\.ConvNet"):   # a bare Conv2d gets [1, 1, C, H, W]
        probe(EnvKey("pixels"), torch.nn.Conv2d(2, 1, 3)).compile(env=env)
    with pytest.raises(ShapeMismatchError, match=r"must be a vector.*Flatten"):
        probe(EnvKey("pixels"), lambda x: x).compile(env=env)
    g = ControlGraph()
    g.add("pi", FunctionBlock(lambda x: x[..., :1]))
    g.data(EnvKey("pixels"), ACTION).data(STATE, "pi")
    with pytest.raises(ShapeMismatchError, match="action is a vector"):
        g.compile(env=env)
    with pytest.raises(ValueError, match="EnvKey must be a key"):
        EnvKey(3)
    with pytest.raises(Exception, match="pass compile\\(env=...\\)"):
        probe(EnvKey("pixels"), SumConv()).compile(state_dim=2, action_dim=1)


def test_observation_key_list_from_a_config_with_a_nested_key_as_sub_list():
    from omegaconf import OmegaConf

    env = CounterEnv((2,), extras=True)
    key = OmegaConf.create({"observation_key": [["agent", "pos"], "velocity"]}).observation_key
    pol = probe().compile(env=env, observation_key=key)
    td = pol.wrap_env(env).rollout(2, pol, break_when_any_done=False)
    assert td["hcgl", "phi", "out"][0, 1].tolist() == [[1, 0, 100], [1, 10, 101]]   # [i, 10 t, 100 + t]
    with pytest.raises(ValueError, match="lists a key twice"):
        probe().compile(env=env, observation_key=["velocity", "velocity"])
