"""``python train.py +exp=<name> [overrides]``: every experiment of the repository (docs/train.md).

A thin shim over :mod:`hcgl_torchrl.train`, which holds the code and is also run from a folder of
your own as ``python -m hcgl_torchrl.train --config-dir ./conf +exp=<name>``.
"""
from hcgl_torchrl.train import (CONF_DIR, build, check_config, cli, env_gamma, main, make_env,  # noqa: F401
                                make_logger, observation_key, restore, run, summary)

if __name__ == "__main__":
    main()
