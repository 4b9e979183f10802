"""File formats shared by the trainer and ``irl/`` (docs/train.md "Outputs", docs/irl.md "Data"):
atomic file writes (:mod:`.files`) and the ``transitions/`` replay-buffer folder with its checksum
sidecar (:mod:`.transitions`).  Nothing here imports the trainer or its runtime."""
from .files import atomic_write_bytes, atomic_write_text
from .transitions import (BufferIntegrityError, UncheckedBufferWarning, buffer_checksums, check_buffer_folder,
                          load_transitions, save_transitions, write_transitions)

__all__ = ["atomic_write_bytes", "atomic_write_text", "BufferIntegrityError", "UncheckedBufferWarning",
           "buffer_checksums", "check_buffer_folder", "load_transitions", "save_transitions", "write_transitions"]
