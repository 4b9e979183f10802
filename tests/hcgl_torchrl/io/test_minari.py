"""Minari datasets (hcgl_torchrl.io.minari): a dataset that ``minari`` itself makes from gymnasium
rollouts (recorded here step by step) read back as exactly those steps, files untouched; the
expert-id field; a block's induced episodes exported and read back; every refusal one line."""
import hashlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

minari = pytest.importorskip("minari")
from minari.data_collector import EpisodeBuffer  # noqa: E402

from block_run import block_run  # noqa: E402
from hcgl_torchrl.io.blocks import block_episodes  # noqa: E402
from hcgl_torchrl.io.minari import MinariDataError, export_run, read_episodes, write_episodes  # noqa: E402
from hcgl_torchrl.io.transitions import write_transitions  # noqa: E402

LENGTHS = (5, 3, 7)
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning:minari.*")   # its metadata advice


def _rollouts(env_id):
    """Episodes of ``env_id`` under seeded random actions, cut after LENGTHS steps: the Minari buffers
    and, kept separately, every (observation, action, next observation, reward) as the env gave it."""
    env = gym.make(env_id)
    env.action_space.seed(0)
    buffers, steps = [], []
    for i, L in enumerate(LENGTHS):
        o, _ = env.reset(seed=10 + i)
        obs, acts, rews, rec = [o], [], [], []
        for _ in range(L):
            a = env.action_space.sample()
            o2, r, _, _, _ = env.step(a)
            rec.append((obs[-1], a, o2, r))
            obs.append(o2), acts.append(a), rews.append(float(r))
        ends = [False] * (L - 1) + [True]
        buffers.append(EpisodeBuffer(id=i, observations=np.stack(obs), actions=np.stack(acts) if np.ndim(acts[0])
                                     else np.asarray(acts), rewards=rews, terminations=[False] * L, truncations=ends))
        steps.append(rec)
    return env, buffers, steps


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(folder).rglob("*")) if p.is_file()}


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "CartPole-v1"])      # Box and Discrete actions
def test_reads_a_dataset_minari_made_from_a_gymnasium_env(env_id, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env, buffers, steps = _rollouts(env_id)
    ds = minari.create_dataset_from_buffers("test/gym-v0", buffers, env=env)
    ds.storage.update_episode_metadata([{"expert_id": e} for e in (7, 3, 7)], range(3))
    before = _snapshot(tmp_path)
    got = read_episodes("test/gym-v0")                      # location from MINARI_DATASETS_PATH
    assert _snapshot(tmp_path) == before                    # reading writes nothing
    assert got.mask.sum(-1).tolist() == list(LENGTHS)
    assert got.expert.tolist() == [1, 0, 1]                 # ids 3 and 7, in order
    for i, rec in enumerate(steps):
        for t, (o, a, o2, r) in enumerate(rec):
            assert got.observation[i, t].tolist() == pytest.approx(np.asarray(o, dtype=np.float64).tolist(), abs=0)
            assert got.next_observation[i, t].tolist() == pytest.approx(np.asarray(o2, np.float64).tolist(), abs=0)
            assert got.action[i, t].tolist() == np.atleast_1d(np.asarray(a, dtype=np.float64)).tolist()
            assert float(got.reward[i, t]) == pytest.approx(r, abs=0)
    assert not bool(got.mask[1, 3:].any()) and float(got.observation[1, 3:].abs().sum()) == 0.0   # padding


def test_without_an_expert_field_each_episode_is_its_own_expert(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env, buffers, _ = _rollouts("Pendulum-v1")
    minari.create_dataset_from_buffers("test/plain-v0", buffers, env=env)
    monkeypatch.delenv("MINARI_DATASETS_PATH")
    assert read_episodes("test/plain-v0", root=tmp_path).expert.tolist() == [0, 1, 2]   # explicit root


def test_missing_dataset_lists_the_local_ones(tmp_path):
    write_episodes("hcgl/a-v0", torch.zeros(1, 2, 1), torch.zeros(1, 2, 1), torch.zeros(1, 2, 1),
                   torch.ones(1, 2, dtype=torch.bool), root=tmp_path)
    with pytest.raises(MinariDataError, match=r"no Minari dataset 'hcgl/b-v0' .*\['hcgl/a-v0'\]"):
        read_episodes("hcgl/b-v0", root=tmp_path)


def test_write_refuses_an_existing_id_and_non_contiguous_episodes(tmp_path):
    x = torch.arange(4.0).view(1, 4, 1)
    m = torch.ones(1, 4, dtype=torch.bool)
    write_episodes("hcgl/c-v0", x, x, x + 1, m, root=tmp_path)
    with pytest.raises(MinariDataError, match="already exists"):
        write_episodes("hcgl/c-v0", x, x, x + 1, m, root=tmp_path)
    with pytest.raises(MinariDataError, match="differs from the following observation by up to 2"):
        write_episodes("hcgl/d-v0", x, x, x + 3, m, root=tmp_path)
    assert not (tmp_path / "hcgl" / "d-v0").exists()


def test_block_episodes_exported_and_read_back(tmp_path):
    run = tmp_path / "run"
    write_transitions(run / "transitions", block_run())
    export_run(run, "hcgl/blocks-v0", block="C_L", root=tmp_path / "ds", expert_by="env")
    got = read_episodes("hcgl/blocks-v0", root=tmp_path / "ds")
    want = block_episodes(block_run(), "C_L")
    assert torch.equal(got.mask, want.steps["mask"])
    for mine, theirs in ((got.observation, "state"), (got.action, "action"), (got.next_observation, "next_state")):
        assert torch.equal(mine[got.mask], want.steps[theirs][got.mask])
    assert [m["env"] for m in got.metadata] == want.episodes["env"].tolist() == [0, 0, 0, 1, 1]
    assert got.expert.tolist() == [0, 0, 0, 1, 1]
    assert got.dataset_metadata["hcgl_block"] == "C_L"


def test_a_dict_observation_space_is_refused_by_name(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    space = gym.spaces.Dict({"pos": gym.spaces.Box(-1.0, 1.0, (2,), np.float32)})
    obs = {"pos": np.zeros((3, 2), dtype=np.float32)}
    buf = EpisodeBuffer(id=0, observations=obs, actions=np.zeros((2, 1), dtype=np.float32), rewards=[0.0, 0.0],
                        terminations=[False, True], truncations=[False, False])
    minari.create_dataset_from_buffers("test/dict-v0", [buf], observation_space=space,
                                       action_space=gym.spaces.Box(-1.0, 1.0, (1,), np.float32))
    with pytest.raises(MinariDataError, match=r"observation space Dict\(.*is not supported.*needs a Box observation"):
        read_episodes("test/dict-v0")
