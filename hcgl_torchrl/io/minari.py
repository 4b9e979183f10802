"""Minari datasets (the Farama offline-RL format): a run's demonstrations written as a local Minari
dataset, and any local Minari dataset read back as dense episodes for ``irl/``.

    python -m hcgl_torchrl.io.minari export RUN_DIR --dataset-id hcgl/ship-small-v0 [--block C_L]
        [--expert-by run|env|episode] [--minari-root DIR]

* **Export** (:func:`export_run`): the complete episodes of ``RUN_DIR/transitions`` -- the
  environment's (cut at ``done``, :meth:`irl.data.Demonstrations.from_flat`) or one control block's
  induced episodes (``--block``, :func:`hcgl_torchrl.io.blocks.block_episodes`) -- as Minari
  episodes: ``observations`` ``[L + 1, d]`` (the states, then the last next state), ``actions``
  ``[L, u]``, ``rewards`` (the environment's ``next.reward``; zeros for a block, whose reward edge is
  not saved), ``terminations`` / ``truncations`` at the last step.  Each episode's metadata holds
  ``expert_id`` (by default the run: every run of ``train.py`` is one agent), ``run`` and ``env``; the
  dataset's metadata holds ``hcgl_gamma`` (from ``RUN_DIR/summary.json``) and ``hcgl_block``.
* **Read** (:func:`read_episodes`): a dataset made by ``minari`` from any environment (a
  ``DataCollector`` or ``create_dataset_from_buffers``) with a ``Box`` observation space and a
  ``Box`` or ``Discrete`` action space, checked before use (the dataset's folder and metadata, every
  episode's lengths) and only opened for reading.  ``expert_field`` names the episode-metadata entry
  that maps episodes to experts (absent: each episode is its own expert).

Location: ``root``, else ``MINARI_DATASETS_PATH``, else Minari's ``~/.minari/datasets``.  Minari
returns one episode at a time, so reading loops over episodes once; padding into ``[N, T]`` is
one tensor scatter.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

__all__ = ["MinariDataError", "MinariEpisodes", "datasets_root", "write_episodes", "read_episodes", "export_run",
           "main"]


class MinariDataError(ValueError):
    """A Minari dataset that cannot be written or read as demonstrations (one-line reason and fix)."""


@dataclass
class MinariEpisodes:
    """Dense episodes of a Minari dataset: ``observation`` / ``next_observation`` ``[N, T, d]``,
    ``action`` ``[N, T, u]``, ``reward`` ``[N, T]``, ``mask`` ``[N, T]`` (float64 / bool, padded at the
    end), ``expert`` ``[N]`` (int ids), each episode's ``metadata`` and the dataset's."""

    observation: torch.Tensor
    action: torch.Tensor
    next_observation: torch.Tensor
    reward: torch.Tensor
    mask: torch.Tensor
    expert: torch.Tensor
    metadata: list = field(default_factory=list)
    dataset_metadata: dict = field(default_factory=dict)


def datasets_root(root=None) -> Path:
    """Where local datasets live: ``root``, else ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    if root is None:
        root = os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets"
    return Path(root).expanduser().absolute()      # Minari's writer mis-joins relative paths


@contextlib.contextmanager
def _root(root: Path):
    """Minari's writer reads ``MINARI_DATASETS_PATH``: point it at ``root`` for the call only."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH")
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _minari():
    try:
        import minari
    except ImportError as err:
        raise MinariDataError(f"Minari is not installed ({err}); pip install 'minari[hdf5]==0.5.4' (Python >= 3.11)") \
            from None
    return minari


def _np(v) -> np.ndarray:
    return torch.as_tensor(v).detach().cpu().numpy()


# ---------------------------------------------------------------------- writing
def write_episodes(dataset_id: str, observation, action, next_observation, mask, *, reward=None, terminated=None,
                   truncated=None, episode_metadata: list | None = None, metadata: dict | None = None, root=None,
                   algorithm_name: str = "hcgl_torchrl", description: str | None = None) -> Path:
    """Write dense episodes (``[N, T, d]`` / ``[N, T, u]``, ``mask [N, T]`` with each episode's valid
    steps first) as the local Minari dataset ``dataset_id`` under :func:`datasets_root`; returns its
    folder.  ``next_observation[t]`` must equal ``observation[t + 1]`` inside each episode (Minari
    stores ``L + 1`` observations).  ``terminated`` / ``truncated`` ``[N]`` flag each episode's end
    (default: truncated); ``episode_metadata`` is one dict per episode.  An existing dataset is
    refused; a failed write leaves nothing behind."""
    import gymnasium as gym

    minari = _minari()
    from minari.data_collector import EpisodeBuffer

    obs, act, nxt = (torch.as_tensor(v, dtype=torch.float64) for v in (observation, action, next_observation))
    mask = torch.as_tensor(mask, dtype=torch.bool)
    N, T = mask.shape
    if obs.shape[:2] != (N, T) or act.shape[:2] != (N, T) or nxt.shape != obs.shape or obs.ndim != 3 or act.ndim != 3:
        raise MinariDataError(f"write_episodes: observation {list(obs.shape)}, action {list(act.shape)}, next "
                              f"observation {list(nxt.shape)} and mask {list(mask.shape)} must be [N, T, d], "
                              f"[N, T, u], [N, T, d] and [N, T]")
    length = mask.sum(-1)
    if bool((length == 0).any()) or bool((mask != (torch.arange(T) < length.unsqueeze(-1))).any()):
        raise MinariDataError("write_episodes: every episode needs >= 1 valid step, all before its padding")
    inner = mask[:, 1:]                                  # steps t >= 1 of each episode: obs[t] == next[t - 1]
    gap = (obs[:, 1:] - nxt[:, :-1]).abs().amax(-1)[inner]
    if gap.numel() and float(gap.max()) != 0.0:
        raise MinariDataError(f"write_episodes: next observation differs from the following observation by up to "
                              f"{float(gap.max()):.3g} inside an episode; Minari stores one observation sequence, "
                              f"so the episodes must be contiguous")
    epm = episode_metadata if episode_metadata is not None else [{} for _ in range(N)]
    if len(epm) != N:
        raise MinariDataError(f"write_episodes: {len(epm)} episode metadata dicts for {N} episodes")
    rew = torch.zeros(N, T, dtype=torch.float64) if reward is None else torch.as_tensor(reward, dtype=torch.float64)
    term = torch.zeros(N, dtype=torch.bool) if terminated is None else torch.as_tensor(terminated, dtype=torch.bool)
    trunc = ~term if truncated is None else torch.as_tensor(truncated, dtype=torch.bool)
    buffers = []
    for i, L in enumerate(length.tolist()):       # Minari takes one buffer per episode
        ends = np.zeros(L, dtype=bool)
        te, tr = ends.copy(), ends.copy()
        te[-1], tr[-1] = bool(term[i]), bool(trunc[i])
        buffers.append(EpisodeBuffer(id=i, observations=np.concatenate([_np(obs[i, :L]), _np(nxt[i, L - 1:L])]),
                                     actions=_np(act[i, :L]), rewards=_np(rew[i, :L]).tolist(),
                                     terminations=te.tolist(), truncations=tr.tolist()))
    root = datasets_root(root)
    folder = root / dataset_id
    if folder.exists():
        raise MinariDataError(f"Minari dataset {dataset_id!r} already exists at {folder}; pick another id or version "
                              f"(e.g. -v1), or delete that folder")
    box = lambda d: gym.spaces.Box(-np.inf, np.inf, (d,), np.float64)  # noqa: E731
    try:
        with _root(root), warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, module="minari")   # advisory metadata hints
            ds = minari.create_dataset_from_buffers(dataset_id, buffers, observation_space=box(obs.shape[-1]),
                                                    action_space=box(act.shape[-1]), algorithm_name=algorithm_name,
                                                    description=description)
        ds.storage.update_episode_metadata(epm, range(N))
        if metadata:
            ds.storage.update_metadata(metadata)
    except Exception as err:
        shutil.rmtree(folder, ignore_errors=True)
        if isinstance(err, MinariDataError):
            raise
        raise MinariDataError(f"could not write Minari dataset {dataset_id!r} ({type(err).__name__}: {err})") from err
    return folder


def export_run(run_dir, dataset_id: str, block: str | None = None, root=None, expert_by: str = "run") -> Path:
    """``run_dir/transitions`` (a ``train.py`` or ``irl.experiments.generate`` run) as the Minari dataset
    ``dataset_id`` (module docstring): the environment's episodes, or block ``block``'s induced
    episodes; ``expert_by`` = ``run`` | ``env`` (each ``(run, env)`` stream) | ``episode``."""
    from irl.data import Demonstrations     # the episode cutting the IRL loaders use

    from .transitions import load_transitions

    run_dir = Path(run_dir)
    if expert_by not in ("run", "env", "episode"):
        raise MinariDataError(f"--expert-by must be run, env or episode, got {expert_by!r}")
    path = run_dir / "transitions"
    if not path.is_dir():
        raise MinariDataError(f"{run_dir}: no transitions/ folder; point at a run directory of train.py "
                              f"(trainer.save_transitions=true) or irl.experiments.generate")
    flat = load_transitions(path)[:]
    demos = Demonstrations.from_flat(flat, source=str(path)) if block is None else \
        Demonstrations.from_block(flat, block, source=str(path))
    run, env = demos.extra["run"].long(), demos.extra["env"].long()
    n = demos.n_trajectories
    expert = {"run": run, "env": run * (int(env.max()) + 1) + env, "episode": torch.arange(n)}[expert_by]
    epm = [{"expert_id": int(x), "run": int(r), "env": int(e)} for x, r, e in zip(expert, run, env)]
    meta = {"hcgl_block": block or "", "hcgl_expert_by": expert_by}
    try:
        meta["hcgl_gamma"] = float(json.loads((run_dir / "summary.json").read_text())["gamma"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    reward = demos.extra.get("reward")
    return write_episodes(dataset_id, demos.observation, demos.action, demos.next_observation, demos.mask,
                          reward=reward, terminated=demos.extra.get("terminated"),
                          truncated=demos.extra.get("truncated"), episode_metadata=epm, metadata=meta, root=root,
                          description=f"{'block ' + block if block else 'environment'} episodes of {run_dir}")


# ---------------------------------------------------------------------- reading
def _flat_dim(space, what: str, dataset_id: str) -> int:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Box):
        return int(np.prod(space.shape)) if space.shape else 1
    if what == "action" and isinstance(space, gym.spaces.Discrete):
        return 1
    kinds = "a Box" if what == "observation" else "a Box or Discrete"
    raise MinariDataError(f"Minari dataset {dataset_id!r}: {what} space {space} is not supported; IRL here needs "
                          f"{kinds} {what} space (flatten Dict / Tuple spaces when recording)")


def read_episodes(dataset_id: str, root=None, expert_field: str = "expert_id") -> MinariEpisodes:
    """The episodes of the local Minari dataset ``dataset_id`` (module docstring); raises
    :class:`MinariDataError` naming what is wrong.  Files are only opened for reading."""
    minari = _minari()

    root = datasets_root(root)
    data = root / dataset_id / "data"
    if not (data / "metadata.json").is_file():
        have = sorted(str(p.parent.parent.relative_to(root)) for p in root.glob("**/data/metadata.json"))
        raise MinariDataError(f"no Minari dataset {dataset_id!r} under {root} (no {data / 'metadata.json'}); local "
                              f"datasets there: {have or 'none'} (set --minari-root or MINARI_DATASETS_PATH)")
    try:
        ds = minari.MinariDataset(data)
        episodes = list(ds.iterate_episodes())
        epm = list(ds.storage.get_episode_metadata(ds.episode_indices))
        dmeta = json.loads((data / "metadata.json").read_text())
    except Exception as err:  # noqa: BLE001 - h5py / json / Minari each raise their own
        raise MinariDataError(f"Minari dataset {dataset_id!r} at {data} could not be read ({type(err).__name__}: "
                              f"{err}); it is incomplete or was altered") from err
    if not episodes:
        raise MinariDataError(f"Minari dataset {dataset_id!r} has no episode")
    d = _flat_dim(ds.observation_space, "observation", dataset_id)
    u = _flat_dim(ds.action_space, "action", dataset_id)
    for ep in episodes:
        L = len(ep.rewards)
        o, a = np.asarray(ep.observations), np.asarray(ep.actions)
        if L == 0 or len(o) != L + 1 or len(a) != L or o.reshape(L + 1, -1).shape[1] != d \
                or a.reshape(L, -1).shape[1] != u:
            size = o.reshape(len(o), -1).shape[-1] if len(o) else "?"
            raise MinariDataError(f"Minari dataset {dataset_id!r}, episode {ep.id}: {len(o)} observations of size "
                                  f"{size}, {len(a)} actions and {L} rewards; expected L + 1 observations of size "
                                  f"{d}, L actions of size {u}, L >= 1")
    lengths = torch.tensor([len(ep.rewards) for ep in episodes])
    N, T = len(episodes), int(lengths.max())
    cat = lambda f: torch.as_tensor(np.concatenate([f(ep) for ep in episodes]), dtype=torch.float64)  # noqa: E731
    obs_all = [np.asarray(ep.observations, dtype=np.float64).reshape(len(ep.rewards) + 1, d) for ep in episodes]
    obs = torch.as_tensor(np.concatenate([o[:-1] for o in obs_all]))
    nxt = torch.as_tensor(np.concatenate([o[1:] for o in obs_all]))
    act = cat(lambda ep: np.asarray(ep.actions, dtype=np.float64).reshape(len(ep.rewards), u))
    rew = cat(lambda ep: np.asarray(ep.rewards, dtype=np.float64))
    rows = torch.repeat_interleave(torch.arange(N), lengths)
    pos = torch.arange(int(lengths.sum())) - torch.repeat_interleave(torch.cumsum(lengths, 0) - lengths, lengths)

    def dense(v):
        out = torch.zeros(N, T, *v.shape[1:], dtype=torch.float64)
        out[rows, pos] = v
        return out

    mask = torch.zeros(N, T, dtype=torch.bool)
    mask[rows, pos] = True
    ids = [m.get(expert_field) for m in epm]
    if all(i is None for i in ids):
        expert = torch.arange(N)
    elif any(i is None for i in ids):
        missing = [k for k, i in enumerate(ids) if i is None]
        raise MinariDataError(f"Minari dataset {dataset_id!r}: episode(s) {missing[:5]} have no {expert_field!r} "
                              f"in their metadata while others do; give every episode one or none")
    else:
        vals = np.asarray(ids)
        _, expert = np.unique(vals if vals.dtype.kind in "iub" else vals.astype(str), return_inverse=True)
        expert = torch.as_tensor(expert, dtype=torch.long)
    return MinariEpisodes(dense(obs), dense(act), dense(nxt), dense(rew), mask, expert, epm, dmeta)


# ---------------------------------------------------------------------- command line
def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m hcgl_torchrl.io.minari", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="write a run's transitions as a local Minari dataset")
    e.add_argument("run_dir", help="run directory holding transitions/ (train.py or irl.experiments.generate)")
    e.add_argument("--dataset-id", required=True, help="Minari id, e.g. hcgl/ship-small-v0")
    e.add_argument("--block", default=None, help="a control block's induced episodes (default: the env's)")
    e.add_argument("--expert-by", choices=("run", "env", "episode"), default="run",
                   help="what one expert is: a run (default), a (run, env) stream or an episode")
    e.add_argument("--minari-root", default=None, help="datasets folder (default: MINARI_DATASETS_PATH or "
                                                       "~/.minari/datasets)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    from irl.cli import quiet_torchrl

    quiet_torchrl()
    try:
        folder = export_run(a.run_dir, a.dataset_id, a.block, a.minari_root, a.expert_by)
        got = read_episodes(a.dataset_id, a.minari_root)
    except ValueError as err:             # MinariDataError, DemonstrationError, BlockSelectionError, ...
        print(f"error: {err}", file=sys.stderr)
        return 2
    what = f"block {a.block} induced" if a.block else "environment"
    print(f"exported {got.mask.shape[0]} {what} episodes ({int(got.mask.sum())} steps, "
          f"{int(got.expert.max()) + 1} experts by {a.expert_by}) to Minari dataset {a.dataset_id!r} at {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
