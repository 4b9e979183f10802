# TorchRL WandbLogger, offline by default (no network needed; `wandb sync <run dir>/wandb/offline-run-*` later).
backend: wandb
# W&B project name.
project: hcgl_torchrl
# true: write offline; false: log online (needs a network and a login).
offline: true
