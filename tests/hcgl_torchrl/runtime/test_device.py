"""The ``device`` key (hcgl_torchrl.runtime.device, docs/device.md).

No accelerator here: the CUDA path is checked by what a CPU can show.
* the key's forms and its one-line errors (a CUDA request on this machine is refused before anything
  is written);
* every tensor and generator of a short HCGL run (ship small, both levels learning) and of a DQN run
  (prey-predator) is on the device asked, given as a string or a ``torch.device``;
* every tensor-creating call of the control cycle and of the learners' updates names its device:
  the graph runs under a torch-function mode that puts a factory call *without* ``device=`` on the
  ``meta`` device, so any such call meets the run's CPU tensors and raises;
* ``move_to_device`` onto ``meta`` (a device as foreign as CUDA is to the CPU): what moves, what is
  kept shared, what stays on the CPU (the replay buffer's index machinery);
* checkpoints load onto the device asked (``map_location``), and a generator state of another
  device type reseeds from it deterministically.
"""
import re
import sys

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torch.overrides import TorchFunctionMode

from train_helpers import ROOT, cfg_for
import train  # the repository root's train.py
from hcgl_torchrl.train import check_resume_overrides
from hcgl_torchrl.config import ConfigError
from hcgl_torchrl.runtime.device import move_to_device, resolve_device
from hcgl_torchrl.runtime.trainer import Trainer

CPU = torch.device("cpu")
SHIP = ["+exp=ship_steering_small", "runs=2", "envs_per_run=2", "progress=false", "agent.high.fit_every=2",
        "agent.low.fit_every=2"]
PREY = ["+exp=prey_predator", "runs=2", "envs_per_run=2", "threads=1", "progress=false", "+env.horizon=40",
        "high.initial_size=6", "high.batch_size=4", "high.hidden=[16]"]
GHAV = ["+exp=ship_steering_big_ghavamzadeh", "runs=2", "envs_per_run=2", "progress=false", "+env.horizon=60",
        "agent.low.fit_every=2"]


# ---------------------------------------------------------------------------------------------- the key
@pytest.mark.parametrize("value,expected", [("cpu", CPU), (CPU, CPU)])
def test_resolve_device_forms(value, expected):
    assert resolve_device(value) == expected


@pytest.mark.parametrize("value", ["gpu", "CPU", "cuda:", "cuda:x", "cuda0", 3, None, "meta"])
def test_resolve_device_refuses_unknown_forms(value):
    with pytest.raises(ConfigError) as e:
        resolve_device(value)
    assert str(e.value) == (f"config key `device` = {value!r} is not allowed: expected one of cpu, cuda, cuda:N, mps "
                            f"(N a CUDA device index, e.g. cuda:1)")
    assert e.value.key == "device"


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
@pytest.mark.parametrize("value", ["cuda", "cuda:0", "cuda:3"])
def test_cuda_request_without_cuda_is_one_line(value):
    why = "this torch is built without CUDA" if torch.version.cuda is None else "torch sees no CUDA device here"
    with pytest.raises(ConfigError) as e:
        resolve_device(value)
    assert str(e.value) == (f"config key `device` = {value!r} is not available: {why} (torch {torch.__version__}); "
                            f"run with device=cpu, or on a machine with a GPU and a CUDA build of torch")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_run_stops_before_anything_is_written(tmp_path):
    with pytest.raises(ConfigError, match=r"^config key `device` = 'cuda' is not available: .*; run with device=cpu"):
        train.run(cfg_for(["+exp=smoke", "device=cuda"]), tmp_path)
    assert not any(tmp_path.iterdir())
    with pytest.raises(ConfigError, match="`device` = 'cuda' is not available"):
        train.build(cfg_for(["+exp=smoke", "device=cuda"]))   # the Python API checks it too


def test_graph_to_checks_the_device():
    _, agent = train.build(cfg_for(["+exp=smoke"]))
    with pytest.raises(ConfigError, match=r"`device` = 'gpu' is not allowed"):
        agent.to("gpu")
    assert agent.to(torch.float64) is agent and agent.device == CPU   # a dtype alone: plain nn.Module.to


def test_device_must_be_a_parameter_of_a_factory_off_the_cpu():
    # an env factory without `device` is still called as before on the CPU (the key is its default)
    from hcgl_torchrl.config.validation import check_factory

    node = {"_target_": "tests_device_factory.make_env"}
    sys.modules["tests_device_factory"] = type(sys)("tests_device_factory")
    sys.modules["tests_device_factory"].make_env = lambda batch_size, seed: None
    try:
        check_factory({"env": node, "device": "cpu"}, "env")
        with pytest.raises(ConfigError, match=r"env factory `tests_device_factory.make_env` does not accept 'device'"):
            check_factory({"env": node, "device": "cuda"}, "env")
    finally:
        del sys.modules["tests_device_factory"]


# ---------------------------------------------------------------------------------------------- every tensor
def _tensors_and_generators(root):
    """Every tensor and torch.Generator reachable from ``root`` (attributes, containers, modules)."""
    from tensordict import TensorDictBase

    seen, out = set(), []

    def walk(o, path):
        if id(o) in seen or o is None or isinstance(o, (bool, int, float, str, bytes, type, torch.dtype, torch.device)):
            return
        seen.add(id(o))
        if isinstance(o, (torch.Tensor, torch.Generator)):
            out.append((path, o))
            return
        if isinstance(o, TensorDictBase) and not isinstance(o, nn.Module):
            out.extend((f"{path}[{k!r}]", v) for k, v in o.items(True, True))
            return
        if isinstance(o, dict):
            for k, v in list(o.items()):
                walk(v, f"{path}[{k!r}]")
            return
        if isinstance(o, (list, tuple, set)):
            for i, v in enumerate(o):
                walk(v, f"{path}[{i}]")
            return
        if type(o).__module__.split(".")[0] in ("threading", "multiprocessing", "logging", "weakref"):
            return
        for k, v in list(getattr(o, "__dict__", {}).items()):
            walk(v, f"{path}.{k}")

    walk(root, "")
    return out


def _learned(stats) -> bool:
    """Every learner reported, and each that counts its updates made some (Q(lambda) reports only
    when it learned)."""
    return bool(stats) and all(float(torch.as_tensor(s.get("updates", 1)).sum()) > 0 for s in stats.values())


@pytest.mark.parametrize("overrides,device", [(SHIP, "cpu"), (PREY, CPU)], ids=["ship_small_hcgl", "prey_predator_dqn"])
def test_every_tensor_of_an_hcgl_and_a_dqn_run_is_on_the_device(overrides, device):
    cfg = cfg_for(overrides + ([f"device={device}"] if isinstance(device, str) else []))
    env, agent = train.build(cfg)
    if not isinstance(device, str):     # the Python API takes a torch.device as well
        agent.to(device)
    tr = Trainer(env, agent, train_episodes=4, eval_episodes=2, steps_per_batch=cfg.trainer.steps_per_batch)
    res = tr.train_epoch(1, keep_batches=True)
    assert set(res.learner_stats) == {"C_H", "C_L"} and _learned(res.learner_stats)   # buffers, optimisers exist
    found = _tensors_and_generators({"agent": agent, "env": tr.tenv, "batches": tr.last_eval_batches,
                                     "J": res.J, "L": res.L, "stats": res.learner_stats})
    assert sum(isinstance(t, torch.Generator) for _, t in found) >= 3
    assert sum(isinstance(t, nn.Parameter) for _, t in found) >= 2
    wrong = [(p, t.device) for p, t in found if t.device != CPU]
    assert not wrong, wrong[:5]
    assert agent.device == CPU and tr.tenv.device == CPU


class UndevicedToMeta(TorchFunctionMode):
    """A factory call without ``device=`` makes a meta tensor (``as_tensor`` of a tensor keeps it)."""

    FACTORIES = {torch.zeros, torch.ones, torch.empty, torch.full, torch.arange, torch.rand, torch.randn,
                 torch.randint, torch.randperm, torch.eye, torch.linspace, torch.tensor, torch.as_tensor,
                 torch.scalar_tensor}

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = dict(kwargs or {})
        if func in self.FACTORIES and kwargs.get("device") is None and not (
                func in (torch.tensor, torch.as_tensor) and args and isinstance(args[0], torch.Tensor)):
            kwargs["device"] = "meta"
        return func(*args, **kwargs)


def _probed(f):
    def probed(*a, **k):
        with UndevicedToMeta():
            return f(*a, **k)

    return probed


def _under_probe(agent):
    """The graph's cycle, its terminal cycle and its learners' updates under :class:`UndevicedToMeta`."""
    for name in ("forward", "terminal_cycle", "learn"):
        setattr(agent, name, _probed(getattr(agent, name)))


def test_the_probe_catches_a_call_without_device():
    x = torch.ones(3)
    with UndevicedToMeta(), pytest.raises(RuntimeError, match="meta"):
        x + torch.arange(3)
    with UndevicedToMeta():
        assert (x + torch.arange(3, device=x.device)).device == CPU


@pytest.mark.parametrize("overrides", [SHIP, PREY, GHAV],
                         ids=["ship_small", "prey_predator_dqn", "ghavamzadeh_qlambda"])
def test_every_tensor_the_cycle_and_the_learners_create_names_its_device(overrides, monkeypatch):
    from hcgl_torchrl.runtime.episodes import EpisodeTracker

    cfg = cfg_for(overrides)
    env, agent = train.build(cfg)
    tr = Trainer(env, agent, train_episodes=4, eval_episodes=2, steps_per_batch=cfg.trainer.steps_per_batch)
    _under_probe(agent)
    for name in ("update", "first_started_done"):    # the Trainer's per-batch episode bookkeeping too
        monkeypatch.setattr(EpisodeTracker, name, _probed(getattr(EpisodeTracker, name)))
    res = tr.train_epoch(1)
    assert _learned(res.learner_stats)
    if overrides is GHAV:    # Q(lambda) learns from every transition
        assert agent.block("C_H").learner.n_transitions > 0


def test_the_loss_learner_names_its_device():
    from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph
    from hcgl_torchrl.learners.torchrl_loss import sac_learner

    sys.path.insert(0, str(ROOT / "bench"))
    import sac_pendulum

    env = sac_pendulum.make_env(2, 0)
    L = sac_learner(3, [-2.0], [2.0], 2, hidden=(8,), seed=0, batch_size=8, initial_size=30, updates_per_decision=0.1,
                    gamma=0.99)
    g = ControlGraph()
    g.add("C", ControlBlock(L.policy, learner=L))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    agent = g.compile(env=env, runs=2).to("cpu")
    tr = Trainer(env, agent, train_episodes=1, eval_episodes=1, steps_per_batch=50, gamma=1.0)
    _under_probe(agent)
    tr.train_epoch(1)
    assert int(torch.as_tensor(L.n_updates).sum()) > 0
    assert L.policy.rng.device == CPU


# ---------------------------------------------------------------------------------------------- moving
def test_move_to_device_moves_tensors_keeps_sharing_and_the_buffer_index_on_the_cpu():
    from hcgl_torchrl.learners.torchrl_loss.policy import OwnedRNG
    from hcgl_torchrl.value.replay import RunReplayBuffer

    lin = nn.Linear(2, 3)
    lin.register_buffer("count", torch.zeros(2))
    opt = torch.optim.Adam(lin.parameters())
    holder = type("Holder", (), {})()
    holder.module, holder.weight, holder.opt = lin, lin.weight, opt         # one parameter, held twice
    holder.plain, holder.items = torch.ones(4), {"a": torch.zeros(1), "b": [torch.ones(2), (torch.ones(1), 3)]}
    holder.td = TensorDict({"x": torch.ones(2, 1)}, batch_size=[2])
    rb = RunReplayBuffer(2, 4, batch_size=1, seed=0)
    rb.extend(TensorDict({"run": torch.tensor([0, 1]), "v": torch.ones(2, 1)}, batch_size=[2]))
    holder.rb, holder.rng = rb, OwnedRNG(5)
    calls = []
    holder.rng._move_to_device = lambda d: calls.append(d)   # objects that move themselves are asked to
    weight = lin.weight
    move_to_device(holder, "meta")
    meta = torch.device("meta")
    assert lin.weight is weight and holder.weight is weight and weight.device == meta    # in place
    assert opt.param_groups[0]["params"][0] is weight
    assert lin.count.device == meta and holder.plain.device == meta and holder.td.device == meta
    assert holder.items["a"].device == meta and holder.items["b"][0].device == meta
    assert holder.items["b"][1][0].device == meta and holder.items["b"][1][1] == 3
    assert rb.storage.device == meta and rb[:]["v"].device == meta         # the rows move
    assert rb._writer.counts.device == CPU and rb._sampler._rng.device == CPU   # the index machinery stays
    assert calls == [meta]


def test_move_to_the_same_device_changes_nothing():
    _, agent = train.build(cfg_for(SHIP))
    before = [(p, t) for p, t in _tensors_and_generators(agent)]
    agent.to("cpu")
    after = _tensors_and_generators(agent)
    assert [id(t) for _, t in before] == [id(t) for _, t in after]      # no tensor nor generator replaced


# ---------------------------------------------------------------------------------------------- checkpoints
def test_checkpoint_loads_onto_the_device_asked(tmp_path):
    from hcgl_torchrl.runtime import checkpoint

    content = {"a": torch.ones(2), "b": {"c": torch.zeros(1, dtype=torch.long)}}
    path = tmp_path / "x.pt"
    path.write_bytes(checkpoint.encode(content))
    back = checkpoint.decode(path, map_location="meta")
    assert back["a"].device == torch.device("meta") and back["b"]["c"].device == torch.device("meta")
    assert checkpoint.decode(path)["a"].device == CPU


def test_generator_state_of_another_device_type_reseeds_deterministically():
    from hcgl_torchrl.runtime.state import load_state

    foreign = {"__generator__": torch.arange(16, dtype=torch.uint8)}     # a CUDA generator's state is 16 bytes
    g1, g2 = load_state(torch.Generator(), foreign), load_state(torch.Generator(), foreign)
    assert torch.equal(torch.rand(3, generator=g1), torch.rand(3, generator=g2))
    own = torch.Generator().manual_seed(7)
    state = {"__generator__": own.get_state()}
    assert torch.equal(torch.rand(3, generator=load_state(torch.Generator(), state)),
                       torch.rand(3, generator=torch.Generator().manual_seed(7)))


def test_resume_may_name_another_device(tmp_path):
    from hcgl_torchrl.runtime.checkpoint import RUNTIME_KEYS

    assert "device" in RUNTIME_KEYS
    run_cfg = cfg_for(["+exp=smoke"])
    check_resume_overrides(["device=cpu"], cfg_for(["+exp=smoke", "device=cpu"]), run_cfg, tmp_path)
    with pytest.raises(ConfigError, match=re.escape("only threads=, progress=, device= and resume_epoch= apply")):
        check_resume_overrides(["seed=3"], cfg_for(["+exp=smoke", "seed=3"]), run_cfg, tmp_path)


def test_owned_rng_state_of_another_device_type_reseeds_deterministically():
    from hcgl_torchrl.learners.torchrl_loss.policy import OwnedRNG

    def draws(rng):
        with rng:
            return torch.rand(3)

    a, b = OwnedRNG(1), OwnedRNG(1)
    a.__setstate__({**a.__getstate__(), "state": torch.arange(16, dtype=torch.uint8)})   # a CUDA stream's state
    b.__setstate__({**b.__getstate__(), "state": torch.arange(16, dtype=torch.uint8)})
    assert torch.equal(draws(a), draws(b))
    same = OwnedRNG(1)
    same.__setstate__(OwnedRNG(1).__getstate__())          # same device type: the stream itself
    assert torch.equal(draws(same), draws(OwnedRNG(1)))


def _sac_agent():
    from hcgl_torchrl import ACTION, REWARD, STATE, ControlBlock, ControlGraph
    from hcgl_torchrl.learners.torchrl_loss import sac_learner

    L = sac_learner(3, [-2.0], [2.0], 2, hidden=(8,), seed=0, batch_size=8, initial_size=30, gamma=0.99)
    g = ControlGraph()
    g.add("C", ControlBlock(L.policy, learner=L))
    g.data(STATE, "C").data("C", ACTION).reward(REWARD, "C")
    sys.path.insert(0, str(ROOT / "bench"))
    import sac_pendulum

    return g.compile(env=sac_pendulum.make_env(2, 0), runs=2)


@pytest.mark.parametrize("which", ["ship_small_hcgl", "prey_predator_dqn", "ghavamzadeh_qlambda", "sac_loss"])
def test_move_to_device_leaves_no_tensor_of_an_agent_behind(which, monkeypatch):
    """Moved onto ``meta`` (generators stand in on the CPU: meta has none), after a short training
    phase (buffers filled, optimisers stepped), every tensor the agent holds is on ``meta``, except
    the replay buffers' CPU index machinery and RNG states (CPU byte tensors on every device)."""
    import hcgl_torchrl.runtime.device as D
    from hcgl_torchrl.learners.torchrl_loss.policy import OwnedRNG

    if which == "sac_loss":
        agent = _sac_agent()
    else:
        cfg = cfg_for({"ship_small_hcgl": SHIP, "prey_predator_dqn": PREY, "ghavamzadeh_qlambda": GHAV}[which])
        env, agent = train.build(cfg)
        Trainer(env, agent, train_episodes=2, eval_episodes=1, steps_per_batch=cfg.trainer.steps_per_batch
                ).train_epoch(1)
    made = []
    monkeypatch.setattr(D, "_generator_on",
                        lambda device, seed: made.append(seed) or torch.Generator().manual_seed(seed))
    monkeypatch.setattr(OwnedRNG, "_move_to_device", lambda self, device: None)
    move_to_device(agent, "meta")

    def cpu_ok(path):
        return any(s in path for s in ("._writer.", "._sampler.")) or path.endswith(("rng.state", "._rng"))

    found = _tensors_and_generators(agent)
    tensors = [(p, t) for p, t in found if isinstance(t, torch.Tensor)]
    left = [(p, t.device) for p, t in tensors if t.device != torch.device("meta") and not cpu_ok(p)]
    assert len(tensors) > 5 and not left, left[:8]
    assert made    # the agent's own generators were re-made
