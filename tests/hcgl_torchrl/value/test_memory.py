"""keep_freed_memory: a freed large block is reused, not faulted in again (counted as the process's
minor page faults, in a fresh process: the setting is process-wide)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

# builds a policy-gradient learner (which asks for the large-block setting), then allocates and fills
# a 64 MiB tensor eleven times; prints the page faults of the last ten
CODE = """
import resource, torch
from hcgl_torchrl.learners import GPOMDP
from hcgl_torchrl.policies import GaussianPolicy
GPOMDP(GaussianPolicy(2, 1, std=1.0), n_episodes=1, step=0.1)
def fill():
    x = torch.empty(8 << 20, dtype=torch.float64)
    x.fill_(1.0)
    return float(x[-1])
fill()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    fill()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(setting: str) -> int:
    env = {**os.environ, "HCGL_KEEP_FREED_MEMORY": setting, "HCGL_COMPAT": "auto"}
    out = subprocess.run([sys.executable, "-c", CODE], cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_policy_gradient_learners_reuse_large_blocks():
    # 10 x 64 MiB = 163840 pages of 4 KiB faulted in when every block is mapped afresh; reused: at most
    # one block's worth (16384 pages: the heap may grow once more)
    assert _faults("0") > 100000
    assert _faults("1") <= 16384 + 1000
