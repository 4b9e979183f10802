"""Demonstrations: expert trajectories as dense ``[N, T]`` tensors, from memory or from a saved
replay buffer, validated once.

:class:`Demonstrations` holds ``observation [..., N, T, d_x]``, ``action [..., N, T, d_u]``,
``next_observation [..., N, T, d_x]`` and ``mask [..., N, T]`` (valid steps; trajectories of
different lengths are padded at the end), in float64.  Leading dimensions ``...`` are optional
(the experiments keep one per repetition).  Sources:

* :meth:`Demonstrations.from_tensordict`: a TensorDict with batch ``[N, T]`` (``mask`` optional);
* :meth:`Demonstrations.from_flat`: flat transitions ``[M]`` as ``train.py`` saves them (one row per
  environment step, with ``run``, ``env``, ``t`` and the ``("next", "done")`` flag): rows are grouped
  by ``(run, env)`` in their stored (time) order and cut into episodes at ``done``; an episode that
  does not start at ``t = 0`` or never reaches ``done`` is dropped (``n_dropped``);
* :meth:`Demonstrations.from_buffer`: the same, from a ``transitions/`` folder
  (:func:`hcgl_torchrl.io.transitions.load_transitions`), checked against its metadata and its
  checksum sidecar before it is read: a truncated or corrupted file is refused by name and the
  folder is left untouched; ``block="C_L"`` gives that control block's induced episodes instead
  (:meth:`Demonstrations.from_block`);
* :meth:`Demonstrations.from_block`: one control block's induced episodes of flat transitions
  (:func:`hcgl_torchrl.io.blocks.block_episodes`): its inputs, outputs and next inputs, cut at its
  own alarms and at the environment's episode ends;
* :meth:`Demonstrations.from_minari`: a local Minari dataset (:mod:`hcgl_torchrl.io.minari`), with
  each episode's expert in ``extra["expert"]``.

The keys read are declared in :class:`DemoKeys` (renamable, e.g. ``action=("hcgl", "C_L", "out")``
for a block's output).  Every problem raises :class:`~irl.errors.DemonstrationError` saying which
key, trajectory or step is wrong.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase

from .errors import DemonstrationError

__all__ = ["DemoKeys", "Demonstrations"]

Key = str | tuple


def _key(k) -> Key:
    """A TensorDict key from a string or a sequence of strings (``["next", "observation"]``)."""
    if isinstance(k, (list, tuple)):
        return tuple(k) if len(k) > 1 else k[0]
    return k


@dataclass(frozen=True)
class DemoKeys:
    """The TensorDict keys the demonstrations are read from (defaults: what ``train.py`` writes)."""

    observation: Key = "observation"
    action: Key = "action"
    next_observation: Key = ("next", "observation")
    done: Key = ("next", "done")
    mask: Key = "mask"
    run: Key = "run"
    env: Key = "env"
    t: Key = "t"

    @classmethod
    def of(cls, keys: "DemoKeys | dict | None") -> "DemoKeys":
        if keys is None:
            return cls()
        if isinstance(keys, DemoKeys):
            return keys
        unknown = set(keys) - set(cls.__dataclass_fields__)
        if unknown:
            raise DemonstrationError(f"unknown demonstration key name(s) {sorted(unknown)}; the names are "
                                     f"{sorted(cls.__dataclass_fields__)}")
        return cls(**{k: _key(v) for k, v in keys.items()})


def _present(td: TensorDictBase) -> list:
    return sorted(str(k) for k in td.keys(include_nested=True, leaves_only=True))


def _require(td: TensorDictBase, keys: list, where: str) -> None:
    missing = [k for k in keys if k not in td.keys(include_nested=True)]
    if missing:
        raise DemonstrationError(
            f"{where}: missing key(s) {missing}; it holds {_present(td)}. IRL needs the state, the action and "
            f"the next state of every step (and the done flag for flat transitions); rename with "
            f"DemoKeys(observation=..., action=..., ...) or --obs-key/--action-key on the command line")


@dataclass
class Demonstrations:
    """Validated expert trajectories (see the module docstring).  ``params`` optionally holds the
    policy parameters that generated each trajectory (``[..., N, P]``, known in synthetic data)."""

    observation: torch.Tensor
    action: torch.Tensor
    next_observation: torch.Tensor
    mask: torch.Tensor | None = None
    params: torch.Tensor | None = None
    source: str = "memory"
    n_dropped: int = 0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        where = f"demonstrations from {self.source}"
        obs, act, nxt = (torch.as_tensor(v) for v in (self.observation, self.action, self.next_observation))
        for name, v in (("observation", obs), ("action", act), ("next observation", nxt)):
            if v.ndim < 3:
                raise DemonstrationError(f"{where}: {name} must be [N, T, d] (trajectories x steps x size), got "
                                         f"shape {list(v.shape)}; a single trajectory is [1, T, d]")
            if not (v.is_floating_point() or v.dtype in (torch.int32, torch.int64)):
                raise DemonstrationError(f"{where}: {name} must hold numbers, got dtype {v.dtype}")
        lead = obs.shape[:-1]
        if act.shape[:-1] != lead or nxt.shape != obs.shape:
            raise DemonstrationError(f"{where}: shapes disagree: observation {list(obs.shape)}, action "
                                     f"{list(act.shape)}, next observation {list(nxt.shape)}; all must share "
                                     f"[..., N, T] and the next observation must match the observation")
        mask = torch.ones(lead, dtype=torch.bool) if self.mask is None else torch.as_tensor(self.mask)
        if mask.shape != lead:
            mask = mask.reshape(lead) if mask.numel() == lead.numel() else mask
        if mask.shape != lead:
            raise DemonstrationError(f"{where}: mask must be [..., N, T] = {list(lead)}, got {list(mask.shape)}")
        mask = mask.to(torch.bool)
        if lead[-2] == 0 or lead[-1] == 0:
            raise DemonstrationError(f"{where}: no steps (shape {list(lead)}); give at least one trajectory")
        empty = ~mask.any(-1)
        if bool(empty.any()):
            i = int(empty.reshape(-1).nonzero()[0, 0]) % lead[-2]
            raise DemonstrationError(f"{where}: trajectory {i} has no valid step (mask all False); drop it")
        self.observation, self.action, self.next_observation = (v.to(torch.float64) for v in (obs, act, nxt))
        self.mask = mask
        for name, v in (("observation", self.observation), ("action", self.action),
                        ("next observation", self.next_observation)):
            bad = ~torch.isfinite(v).all(-1) & mask
            if bool(bad.any()):
                idx = bad.nonzero()[0].tolist()
                raise DemonstrationError(
                    f"{where}: {name} is NaN or infinite at trajectory {idx[-2]}, step {idx[-1]}"
                    f"{' (batch index ' + str(idx[:-2]) + ')' if len(idx) > 2 else ''} ({int(bad.sum())} step(s) in "
                    f"all); remove those trajectories or fix the recording")
        if self.params is not None:
            p = torch.as_tensor(self.params, dtype=torch.float64)
            if p.shape[:-1] != lead[:-1]:
                raise DemonstrationError(f"{where}: params must be [..., N, P] with [..., N] = {list(lead[:-1])}, "
                                         f"got {list(p.shape)}")
            self.params = p

    # ------------------------------------------------------------------ shape
    @property
    def n_trajectories(self) -> int:
        return int(self.observation.shape[-3])

    @property
    def horizon(self) -> int:
        return int(self.observation.shape[-2])

    @property
    def obs_dim(self) -> int:
        return int(self.observation.shape[-1])

    @property
    def action_dim(self) -> int:
        return int(self.action.shape[-1])

    @property
    def lengths(self) -> torch.Tensor:
        return self.mask.sum(-1)

    def select(self, index) -> "Demonstrations":
        """The trajectories ``index`` (an int tensor or slice over the ``N`` dimension)."""
        return replace(self, observation=self.observation[..., index, :, :], action=self.action[..., index, :, :],
                       next_observation=self.next_observation[..., index, :, :], mask=self.mask[..., index, :],
                       params=None if self.params is None else self.params[..., index, :], extra=dict(self.extra))

    def to_tensordict(self) -> TensorDict:
        """``[..., N, T]`` TensorDict with the default :class:`DemoKeys` names (round-trips)."""
        return TensorDict({"observation": self.observation, "action": self.action,
                           "next": {"observation": self.next_observation}, "mask": self.mask},
                          batch_size=self.mask.shape)

    # ------------------------------------------------------------------ sources
    @classmethod
    def from_tensordict(cls, td: TensorDictBase, keys: DemoKeys | dict | None = None,
                        source: str = "a TensorDict") -> "Demonstrations":
        """From a TensorDict with batch ``[..., N, T]`` (``mask`` optional: all steps valid)."""
        keys = DemoKeys.of(keys)
        if len(td.batch_size) < 2:
            raise DemonstrationError(f"{source}: batch size must be [N, T] (trajectories x steps), got "
                                     f"{list(td.batch_size)}; flat transitions go through from_flat()")
        _require(td, [keys.observation, keys.action, keys.next_observation], source)
        mask = td.get(keys.mask) if keys.mask in td.keys(include_nested=True) else None
        if mask is not None:
            mask = mask.reshape(td.batch_size)
        return cls(td.get(keys.observation), td.get(keys.action), td.get(keys.next_observation), mask,
                   source=source)

    @classmethod
    def from_buffer(cls, path, keys: DemoKeys | dict | None = None, block: str | None = None) -> "Demonstrations":
        """From a ``transitions/`` replay-buffer folder written by ``train.py`` (or any ``rb.dumps``
        folder of flat transitions).  The folder is checked first
        (:func:`hcgl_torchrl.io.transitions.check_buffer_folder`: file sizes against the declared
        shapes and dtypes, then the ``checksums.json`` digests); a failed check raises
        :class:`~irl.errors.DemonstrationError` naming the file.  Without ``checksums.json`` the
        folder loads with an ``UncheckedBufferWarning``.  ``block``: that control block's induced
        episodes (:meth:`from_block`; ``keys`` must then be left at their defaults)."""
        from hcgl_torchrl.io.transitions import load_transitions

        if block is not None and keys is not None and DemoKeys.of(keys) != DemoKeys():
            raise DemonstrationError(f"block={block!r} reads the block's own keys (hcgl.{block}.in / out); drop the "
                                     f"renamed keys (--obs-key / --action-key / --next-obs-key) or the block")

        try:
            rb = load_transitions(path)
        except ValueError as err:
            raise DemonstrationError(str(err)) from err
        if len(rb) == 0:
            raise DemonstrationError(f"{path}: the replay buffer is empty; record some episodes first")
        if block is not None:
            return cls.from_block(rb[:], block, source=str(Path(path)))
        return cls.from_flat(rb[:], keys, source=str(Path(path)))

    @classmethod
    def from_block(cls, flat: TensorDictBase, block: str, source: str = "flat transitions") -> "Demonstrations":
        """Control block ``block``'s complete induced episodes of saved transitions
        (:func:`hcgl_torchrl.io.blocks.block_episodes`): observation = the block's input, action = its
        output, next observation = its input at its next decision (or at the terminal cycle when the
        environment episode ends first); ``extra`` holds each episode's ``run``, ``env``, ``t`` and
        end flags."""
        from hcgl_torchrl.io.blocks import block_episodes

        try:
            be = block_episodes(flat, block)
        except ValueError as err:
            raise DemonstrationError(f"{source}: {err}") from None
        s, ep = be.steps, be.episodes
        return cls(s["state"], s["action"], s["next_state"], s["mask"], source=f"{source} (block {block})",
                   n_dropped=be.n_dropped, extra={"run": ep["run"], "env": ep["env"], "t": ep["t"], "block": block,
                                                  "terminated": ep["terminated"] | ep["local_terminal"],
                                                  "truncated": ep["truncated"]})

    @classmethod
    def from_minari(cls, dataset_id: str, root=None, expert_field: str = "expert_id") -> "Demonstrations":
        """The episodes of the local Minari dataset ``dataset_id`` (under ``root``, else
        ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``), checked before use and only read
        (:func:`hcgl_torchrl.io.minari.read_episodes`); ``extra["expert"]`` maps each episode to its
        expert (the episode metadata field ``expert_field``; absent: one expert per episode), and
        ``extra["run"]`` / ``extra["env"]`` come back when the dataset was exported from a run."""
        from hcgl_torchrl.io.minari import read_episodes

        try:
            got = read_episodes(dataset_id, root, expert_field)
        except ValueError as err:
            raise DemonstrationError(str(err)) from None
        extra = {"expert": got.expert, "reward": got.reward, "metadata": got.dataset_metadata}
        for k in ("run", "env"):
            if all(k in m for m in got.metadata):
                extra[k] = torch.tensor([int(m[k]) for m in got.metadata])
        return cls(got.observation, got.action, got.next_observation, got.mask, source=f"Minari dataset {dataset_id}",
                   extra=extra)

    @classmethod
    def from_flat(cls, flat: TensorDictBase, keys: DemoKeys | dict | None = None,
                  source: str = "flat transitions") -> "Demonstrations":
        """From flat transitions ``[M]`` (see the module docstring); vectorised, no loop over rows."""
        keys = DemoKeys.of(keys)
        if len(flat.batch_size) != 1:
            flat = flat.reshape(-1)
        _require(flat, [keys.observation, keys.action, keys.next_observation, keys.done], source)
        M = flat.batch_size[0]
        have = flat.keys(include_nested=True)
        col = lambda k: flat.get(k).reshape(M, -1)  # noqa: E731
        ids = lambda k: col(k)[:, 0].to(torch.long) if k in have else torch.zeros(M, dtype=torch.long)  # noqa: E731
        run, env = ids(keys.run), ids(keys.env)
        group = run * (int(env.max()) + 1) + env
        order = torch.sort(group, stable=True).indices             # stored order within each (run, env)
        group = group[order]
        obs, act, nxt = (col(k)[order] for k in (keys.observation, keys.action, keys.next_observation))
        done = col(keys.done)[order, 0].to(torch.bool)
        t = ids(keys.t)[order] if keys.t in have else None
        start = torch.ones(M, dtype=torch.bool)
        start[1:] = (group[1:] != group[:-1]) | done[:-1]
        if t is not None:
            start |= t == 0
        ep = torch.cumsum(start.long(), 0) - 1
        first = start.nonzero()[:, 0]
        length = torch.bincount(ep, minlength=first.numel())
        complete = done[first + length - 1]
        if t is not None:
            complete &= t[first] == 0
        if not bool(complete.any()):
            raise DemonstrationError(f"{source}: no complete episode among {M} steps (an episode must start at "
                                     f"t = 0 and end with done = True in its (run, env) stream); save whole "
                                     f"evaluation episodes")
        keep = complete[ep]
        new_id = torch.cumsum(complete.long(), 0) - 1
        n, T = int(complete.sum()), int(length[complete].max())
        rows, pos = new_id[ep][keep], (torch.arange(M) - first[ep])[keep]

        def dense(v):
            out = torch.zeros(n, T, v.shape[-1], dtype=torch.float64)
            out[rows, pos] = v[keep].to(torch.float64)
            return out

        mask = torch.zeros(n, T, dtype=torch.bool)
        mask[rows, pos] = True
        extra = {"run": run[order][first[complete]], "env": env[order][first[complete]]}
        last = (first + length - 1)[complete]
        for name in ("terminated", "truncated"):     # how each episode ended (when saved)
            if ("next", name) in have:
                extra[name] = col(("next", name))[order, 0].to(torch.bool)[last]
        if ("next", "reward") in have:
            extra["reward"] = dense(col(("next", "reward"))[order, :1])[..., 0]
        # padded steps are zeros; every computation masks them out
        return cls(dense(obs), dense(act), dense(nxt), mask, source=source, n_dropped=int((~complete).sum()),
                   extra=extra)
