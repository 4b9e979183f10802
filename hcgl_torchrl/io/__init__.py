"""File formats shared by the trainer and ``irl/`` (docs/train.md "Outputs", docs/irl.md "Data"):
atomic file writes (:mod:`.files`), the ``transitions/`` replay-buffer folder with its checksum
sidecar (:mod:`.transitions`) and one control block's induced episodes read back from it
(:mod:`.blocks`).  Nothing here imports the trainer or its runtime.

The names below are imported on first use (PEP 562), so that reading a folder with
:func:`.transitions.read_transitions` needs torch alone (no tensordict, no TorchRL)."""
from .._lazy import lazy_exports

_EXPORTS = {"BlockEpisodes": "blocks", "BlockSelectionError": "blocks", "add_next_inputs": "blocks",
            "block_episodes": "blocks", "saved_blocks": "blocks",
            "atomic_write_bytes": "files", "atomic_write_text": "files", "BufferIntegrityError": "transitions",
            "UncheckedBufferWarning": "transitions", "buffer_checksums": "transitions",
            "check_buffer_folder": "transitions", "load_transitions": "transitions", "read_transitions": "transitions",
            "save_transitions": "transitions", "write_transitions": "transitions"}

__all__ = list(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
