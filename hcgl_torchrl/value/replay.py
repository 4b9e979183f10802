"""One replay buffer per control block, partitioned by run (``TensorDictReplayBuffer``).

Storage: one ``LazyTensorStorage`` (or ``LazyMemmapStorage``) of ``n_runs * capacity`` rows; run
``r`` owns rows ``[r * capacity, (r + 1) * capacity)``.  :class:`RunPartitionedWriter` writes each
transition into its run's segment, round robin within the segment (the oldest transition of that
run is overwritten once it holds ``capacity``); :class:`RunStratifiedSampler` draws ``batch_size``
transitions *per run*, uniformly among that run's filled rows, from the buffer's seeded generator,
so ``sample()`` returns ``[n_runs * batch_size]`` rows, run-major (``sample_runs()``: ``[R, B]``).

Saving uses TorchRL's ``dumps``/``loads`` (storage memmaps, writer state, generator state) plus a
manifest ``hcgl_replay.json`` written last.  :meth:`RunReplayBuffer.loads` validates the folder
before TorchRL reads it and raises :class:`ReplayBufferFormatError` saying what is wrong and how to
fix it: missing folder, a folder not written by this class (foreign), an interrupted save, a
truncated or missing storage file, or a buffer saved with another layout (runs, capacity, keys).
The storage bookkeeping of the writer and the fast row gather of :meth:`RunReplayBuffer.sample_runs`
use private TorchRL names through :mod:`hcgl_torchrl._compat` (stock public calls on untested
versions or with ``HCGL_COMPAT=stock``).  Pitfalls of TorchRL 0.14's buffers handled here: ``loads`` needs the sampler type used by ``dumps``
(always ours here); ``LazyMemmapStorage`` refuses a non-empty scratch folder, so memmap storages
get a fresh temporary folder (removed with the buffer) unless one is given.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import weakref
from pathlib import Path

import torch
from tensordict import TensorDictBase

from .. import _compat as compat
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.data.replay_buffers.writers import Writer

__all__ = ["RunReplayBuffer", "RunPartitionedWriter", "RunStratifiedSampler", "ReplayBufferFormatError"]

FORMAT = "hcgl_torchrl.value.RunReplayBuffer/1"
MANIFEST = "hcgl_replay.json"


class ReplayBufferFormatError(RuntimeError):
    """A saved replay-buffer folder cannot be loaded; the message says why and what to do."""


class RunPartitionedWriter(Writer):
    """Round robin within each run's segment of the storage; reads the run of each row from ``run_key``."""

    def __init__(self, n_runs: int, capacity: int, run_key="run"):
        super().__init__()
        self.n_runs, self.capacity, self.run_key = int(n_runs), int(capacity), run_key
        self._cursor = torch.zeros(self.n_runs, dtype=torch.long)   # total writes per run

    @property
    def counts(self) -> torch.Tensor:
        """Filled rows per run, ``[R]``."""
        return self._cursor.clamp(max=self.capacity)

    def add(self, data):
        return self.extend(data.unsqueeze(0))[0]

    def extend(self, data: TensorDictBase) -> torch.Tensor:
        # the index machinery (cursors, sampler draws) lives on the CPU, whatever the storage's device:
        # one device-to-host copy of the run indices per extend (docs/device.md, "Host syncs")
        run = data.get(self.run_key).long().reshape(-1).cpu()
        if run.numel() and (int(run.min()) < 0 or int(run.max()) >= self.n_runs):
            raise ValueError(f"RunReplayBuffer: run index out of range [0, {self.n_runs}): got "
                             f"{int(run.min())}..{int(run.max())}")
        order = torch.argsort(run, stable=True)
        run_s = run[order]
        per_run = torch.bincount(run_s, minlength=self.n_runs)
        first = torch.cumsum(per_run, 0) - per_run
        rank = torch.arange(run_s.numel(), device=run_s.device) - first[run_s]
        pos = (self._cursor[run_s] + rank) % self.capacity
        slot_s = run_s * self.capacity + pos
        slot = torch.empty_like(slot_s)
        slot[order] = slot_s                  # the index of every input row (TorchRL writes it back)
        # more rows of one run than its capacity in one call: only the newest are written
        keep = rank >= (per_run - self.capacity).clamp(min=0)[run_s]
        if keep.any():
            # the storage's length is the high-water mark of written rows (it serves reads only);
            # the per-run fill is ``counts``
            compat.storage_write(self._storage, slot_s[keep], data[order[keep]])
        self._cursor += per_run
        return slot

    def _empty(self, empty_write_count: bool = True) -> None:
        self._cursor.zero_()

    def state_dict(self):
        return {"n_runs": self.n_runs, "capacity": self.capacity, "cursor": self._cursor.tolist()}

    def load_state_dict(self, state):
        if (state["n_runs"], state["capacity"]) != (self.n_runs, self.capacity):
            raise ReplayBufferFormatError(
                f"RunReplayBuffer: saved layout n_runs={state['n_runs']}, capacity={state['capacity']} differs from "
                f"this buffer's n_runs={self.n_runs}, capacity={self.capacity}; build the learner with the saved settings")
        self._cursor = torch.tensor(state["cursor"], dtype=torch.long)

    def dumps(self, path):
        path = Path(path)
        path.mkdir(exist_ok=True)
        (path / "run_writer.json").write_text(json.dumps(self.state_dict()))

    def loads(self, path):
        self.load_state_dict(json.loads((Path(path) / "run_writer.json").read_text()))

    def __repr__(self):
        return f"{type(self).__name__}(n_runs={self.n_runs}, capacity={self.capacity})"


class RunStratifiedSampler(Sampler):
    """``batch_size / n_runs`` rows per run, uniform among the run's filled rows (the buffer's generator)."""

    def __init__(self, writer: RunPartitionedWriter):
        self.writer = writer

    def sample(self, storage, batch_size: int):
        w = self.writer
        if batch_size % w.n_runs:
            raise ValueError(f"RunReplayBuffer: batch size {batch_size} is not a multiple of n_runs={w.n_runs}")
        counts = w.counts
        if bool((counts == 0).any()):
            raise RuntimeError(f"RunReplayBuffer: runs {torch.nonzero(counts == 0)[:, 0].tolist()} have no "
                               f"transitions yet; extend the buffer before sampling")
        b = batch_size // w.n_runs
        u = torch.rand(w.n_runs, b, generator=self._rng, device=self._rng.device)
        pos = (u * counts.unsqueeze(1)).long().clamp(max=(counts - 1).unsqueeze(1))
        return (pos + torch.arange(w.n_runs, device=pos.device).unsqueeze(1) * w.capacity).reshape(-1), {}

    def _empty(self):
        pass

    def dumps(self, path):
        Path(path).mkdir(exist_ok=True)

    def loads(self, path):
        pass

    def state_dict(self):
        return {}

    def load_state_dict(self, state):
        pass


class RunReplayBuffer(TensorDictReplayBuffer):
    """A ``TensorDictReplayBuffer`` of ``n_runs`` segments of ``capacity`` rows each.

    Args:
        n_runs / capacity: runs and maximum transitions kept per run.
        batch_size: transitions sampled *per run* by :meth:`sample_runs`.
        seed: seed of the buffer's own generator (sampling).
        storage: ``"tensor"`` (RAM) or ``"memmap"`` (disk-backed, in ``scratch_dir`` or a fresh
            temporary folder).
    """

    def __init__(self, n_runs: int, capacity: int, batch_size: int, seed: int = 0, storage: str = "tensor",
                 scratch_dir: str | None = None, run_key="run"):
        if storage not in ("tensor", "memmap"):
            raise ValueError(f"RunReplayBuffer: storage must be 'tensor' or 'memmap', got {storage!r}")
        rows = int(n_runs) * int(capacity)
        own_dir = None
        if storage == "tensor":
            st = LazyTensorStorage(rows)
        else:
            own_dir = None if scratch_dir else tempfile.mkdtemp(prefix="hcgl_rb_")
            st = LazyMemmapStorage(rows, scratch_dir=scratch_dir or own_dir)
        writer = RunPartitionedWriter(n_runs, capacity, run_key)
        super().__init__(storage=st, writer=writer, sampler=RunStratifiedSampler(writer),
                         batch_size=int(batch_size) * int(n_runs),
                         generator=torch.Generator().manual_seed(int(seed)))
        self.n_runs, self.capacity, self.per_run_batch = int(n_runs), int(capacity), int(batch_size)
        if own_dir is not None:   # a scratch folder we made goes away with the buffer
            weakref.finalize(self, shutil.rmtree, own_dir, True)

    @property
    def counts(self) -> torch.Tensor:
        """Transitions held per run, ``[R]``."""
        return self._writer.counts

    def __len__(self) -> int:
        return int(self.counts.sum())

    def sample_runs(self) -> TensorDictBase:
        """``[R, batch_size]`` transitions, row ``r`` from run ``r`` only.

        The learners' fast path: the sampler, then the rows (:func:`hcgl_torchrl._compat.storage_take`:
        one ``index_select`` per stored field of the storage's TensorDict, or the public ``get`` on
        the stock path), as ``sample()`` does, without its locking, prefetch, transform and
        ``index``-info steps (this buffer has none of them, and they cost time on every call);
        ``index_select`` beats the storage's advanced indexing (``td[index]``, several times slower
        for ``[M, 4]`` fields; docs/value.md, "Performance").  Same rows, same generator draws as
        ``sample()`` (tested)."""
        index, _ = self._sampler.sample(self._storage, self._batch_size)
        return compat.storage_take(self._storage, index, (self.n_runs, self.per_run_batch))

    # ------------------------------------------------------------------ save / load
    def _layout(self) -> dict:
        """Format, sizes and every stored key's full shape and dtype (public ``get`` of one row)."""
        st, rows = self.storage.get(slice(0, 1)), self.storage.max_size
        return {"format": FORMAT, "n_runs": self.n_runs, "capacity": self.capacity,
                "keys": {".".join(k) if isinstance(k, tuple) else k:
                         {"shape": [rows, *v.shape[1:]], "dtype": str(v.dtype)}
                         for k, v in st.items(include_nested=True, leaves_only=True)}}

    def dumps(self, path):
        """Save to the folder ``path`` (replaced atomically: a failed save leaves the old one intact)."""
        if not self._storage.initialized:
            raise RuntimeError("RunReplayBuffer: nothing to save, the buffer has never been extended")
        path = Path(path).absolute()
        tmp = Path(tempfile.mkdtemp(prefix=path.name + ".saving-", dir=path.parent))
        try:
            super().dumps(tmp)
            layout = self._layout()
            layout["cursor"] = self._writer._cursor.tolist()
            (tmp / MANIFEST).write_text(json.dumps(layout, indent=1))
            old = None
            if path.exists():
                old = path.with_name(path.name + ".old-" + tmp.name.rsplit("-", 1)[-1])
                os.replace(path, old)
            os.replace(tmp, path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def loads(self, path):
        """Load a folder written by :meth:`dumps` (in any process) after validating it."""
        path = Path(path).absolute()
        manifest = self.check_folder(path)
        if self._storage.initialized:
            mine = self._layout()["keys"]
            if mine != manifest["keys"]:
                raise ReplayBufferFormatError(
                    f"replay buffer at {path} holds keys {sorted(manifest['keys'])} with other shapes/dtypes than this "
                    f"buffer's {sorted(mine)}; load it into a freshly built learner of the same configuration")
        super().loads(path)

    def check_folder(self, path) -> dict:
        """Validate a saved folder against this buffer's layout; return its manifest."""
        path = Path(path)
        fix = "save it again with learner.save_buffer(path) (or RunReplayBuffer.dumps)"
        if not path.is_dir():
            raise ReplayBufferFormatError(f"replay buffer folder {path} does not exist (or is not a folder); {fix}")
        mf = path / MANIFEST
        if not mf.exists():
            what = ("a TorchRL replay buffer not written by hcgl_torchrl's RunReplayBuffer"
                    if (path / "buffer_metadata.json").exists() else "not a replay buffer folder")
            raise ReplayBufferFormatError(f"{path} is {what} (no {MANIFEST}); point to a folder written by "
                                          f"RunReplayBuffer.dumps, or {fix}")
        try:
            manifest = json.loads(mf.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ReplayBufferFormatError(f"{mf} is not valid JSON ({e}): the save was interrupted or the file was "
                                          f"edited; {fix}") from None
        if manifest.get("format") != FORMAT:
            raise ReplayBufferFormatError(f"{mf} has format {manifest.get('format')!r}, expected {FORMAT!r}: a foreign "
                                          f"or newer buffer; {fix}")
        if (manifest["n_runs"], manifest["capacity"]) != (self.n_runs, self.capacity):
            raise ReplayBufferFormatError(
                f"replay buffer at {path} was saved with n_runs={manifest['n_runs']}, capacity={manifest['capacity']}; "
                f"this buffer has n_runs={self.n_runs}, capacity={self.capacity}: build the learner with the saved "
                f"settings (or start a new buffer)")
        for name in ("buffer_metadata.json", "storage/storage_metadata.json", "writer/run_writer.json"):
            if not (path / name).exists():
                raise ReplayBufferFormatError(f"replay buffer at {path} is incomplete: {name} is missing; {fix}")
        for key, spec in manifest["keys"].items():
            f = path / "storage" / (key.replace(".", "/") + ".memmap")
            dtype = getattr(torch, spec["dtype"].replace("torch.", ""))
            n = 1
            for s in spec["shape"]:
                n *= s
            expected = n * torch.empty((), dtype=dtype).element_size()
            if not f.exists():
                raise ReplayBufferFormatError(f"replay buffer at {path} is incomplete: storage file {f.name} for key "
                                              f"{key!r} is missing; {fix}")
            if f.stat().st_size != expected:
                raise ReplayBufferFormatError(
                    f"replay buffer at {path} is truncated or corrupted: {f.relative_to(path)} has {f.stat().st_size} "
                    f"bytes, expected {expected} (key {key!r}, shape {spec['shape']}, {spec['dtype']}); {fix}")
        return manifest
