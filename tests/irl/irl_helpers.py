"""Helpers of the IRL tests: small LQR expert data, replay-buffer folders in train.py's format, and
train.py runs of composed configs."""
import math

import torch

from envs.lqr import LQREnv


def lqr_rollout(theta, dim=2, std=0.0, seed=0, T=50, start="fixed"):
    """``env.rollout`` TensorDict ``[1, N, T]`` of ``u = theta * x (+ std eps)`` on the IRL LQR."""
    from tensordict.nn import TensorDictModule

    g = torch.Generator().manual_seed(seed)
    N = theta.shape[0]
    env = LQREnv([1, N], dim=dim, dtype=torch.float64, seed=seed + 1, start=start, horizon=T)
    act = lambda x: theta * x + (std * torch.randn(x.shape, generator=g, dtype=torch.float64) if std else 0.0)  # noqa: E731
    with torch.no_grad():
        return env.rollout(T, policy=TensorDictModule(act, in_keys=["observation"], out_keys=["action"]))


def expert_theta(dim, n, var=1e-3, seed=0):
    """``(theta* [dim], theta [n, dim] ~ N(theta*, var I), omega*)`` of the thesis's LQR experts."""
    from irl.experiments.lqr import expert_gains

    omega = {2: [0.3, 0.7], 3: [0.2, 0.7, 0.1]}[dim]
    mu = expert_gains(dim, omega, 0.9)
    g = torch.Generator().manual_seed(seed)
    theta = mu + math.sqrt(var) * torch.randn(n, dim, generator=g, dtype=torch.float64)
    return mu, theta, torch.tensor(omega, dtype=torch.float64)


def save_buffer(td, folder):
    """Write ``td [R, E, T]`` as train.py does (``hcgl_torchrl.io.transitions.save_transitions``) to
    ``folder/transitions``; returns the buffer folder."""
    from pathlib import Path

    from hcgl_torchrl.io.transitions import save_transitions

    return save_transitions(Path(folder) / "transitions", [td])


def compose(overrides):
    """The composed conf/config.yaml with ``overrides`` (as train.py sees it)."""
    from pathlib import Path

    from hydra import compose as _compose
    from hydra import initialize_config_dir

    conf = Path(__file__).resolve().parents[2] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return _compose(config_name="config", overrides=overrides)


def run_train(overrides, run_dir):
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[2])
    if root not in sys.path:
        sys.path.insert(0, root)
    import train

    return train.run(compose(overrides), run_dir)
