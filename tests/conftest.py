"""Repository-wide test settings: one torch thread (small tensors on a 2-core machine: a second
intra-op thread only adds contention; with other jobs running it made tests 10-25x slower)."""
import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
import hcgl_torchrl.config.store  # noqa: E402,F401  (the settings dataclasses in Hydra's ConfigStore, for compose())
