"""Helpers shared by the tests that run ``train.py`` (the shim over :mod:`hcgl_torchrl.train`): the
repository root, the composed config of a list of overrides, and ``train.py`` as a subprocess.

Imported as ``from train_helpers import ...`` (tests/hcgl_torchrl/conftest.py puts this folder on
``sys.path``); importing it also puts the repository root there, so ``import train`` works."""
import os
import subprocess
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[2]
CONF = str(ROOT / "conf")
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def cfg_for(overrides):
    """The ``config`` of ``conf/`` composed with ``overrides`` (a list of Hydra override strings)."""
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def train_cli(args, cwd, **kw):
    """``python train.py *args`` started in ``cwd`` (stdout and stderr merged, text): a ``Popen``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), HYDRA_FULL_ERROR="0")
    return subprocess.Popen([sys.executable, str(ROOT / "train.py"), *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)
