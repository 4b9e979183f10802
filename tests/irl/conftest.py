"""IRL tests: one torch thread; shared helpers live in irl_helpers.py (put on sys.path here)."""
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))   # irl_helpers


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Single-threaded torch inside these tests (the box is shared); restored afterwards."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
