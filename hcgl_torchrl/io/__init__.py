"""File formats shared by the trainer and ``irl/`` (docs/train.md "Outputs", docs/irl.md "Data"):
atomic file writes (:mod:`.files`), the ``transitions/`` replay-buffer folder with its checksum
sidecar (:mod:`.transitions`) and one control block's induced episodes read back from it
(:mod:`.blocks`).  Nothing here imports the trainer or its runtime."""
from .blocks import BlockEpisodes, BlockSelectionError, add_next_inputs, block_episodes, saved_blocks
from .files import atomic_write_bytes, atomic_write_text
from .transitions import (BufferIntegrityError, UncheckedBufferWarning, buffer_checksums, check_buffer_folder,
                          load_transitions, save_transitions, write_transitions)

__all__ = ["BlockEpisodes", "BlockSelectionError", "add_next_inputs", "block_episodes", "saved_blocks",
           "atomic_write_bytes", "atomic_write_text", "BufferIntegrityError", "UncheckedBufferWarning",
           "buffer_checksums", "check_buffer_folder", "load_transitions", "save_transitions", "write_transitions"]
