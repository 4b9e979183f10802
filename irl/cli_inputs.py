"""The files that ``irl.cli`` reads besides the demonstrations: ``--known-distribution`` (the experts'
parameter distribution, thesis §5.4's SOME-IRL with ``p(theta | rho)`` known) and ``--expert-gain``
(GIRL's exact policy parameters), as ``.json`` or ``.npz``, each checked against the policy model and
the data before use, with an error that names the file, the key and the expected shape."""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import DemonstrationError

if TYPE_CHECKING:
    import torch

__all__ = ["known_distribution", "expert_gain"]


def _read_arrays(path: str, flag: str, names: tuple, required: tuple) -> dict:
    """The arrays ``names`` of a ``.json`` (an object of nested lists) or ``.npz`` file as float64 tensors;
    a missing file, another format or a missing required name is a one-line error naming ``flag``."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise DemonstrationError(f"{flag}: no file {p}; give a .json or .npz file with {', '.join(required)} "
                                 f"(docs/irl.md, python -m irl.cli)")
    try:
        if p.suffix == ".json":
            raw = json.loads(p.read_text())
            if not isinstance(raw, dict):
                raise ValueError("expected a JSON object")
        elif p.suffix == ".npz":
            import numpy as np

            with np.load(p) as z:
                raw = {k: z[k] for k in z.files}
        else:
            raise ValueError(f"unknown format {p.suffix!r}, expected .json or .npz")
        missing = [k for k in required if k not in raw]
        if missing:
            raise ValueError(f"missing {missing}, it holds {sorted(raw)}")
        return {k: torch.as_tensor(raw[k], dtype=torch.float64) for k in names if k in raw}
    except (ValueError, TypeError, OSError) as err:
        raise DemonstrationError(f"{flag} {p}: {err}; give {', '.join(required)} (docs/irl.md)") from None


def _shape(t) -> list:
    return list(t.shape)


def known_distribution(path: str, model, demos) -> dict:
    """``--known-distribution FILE``: the experts' parameter distribution ``N(mean [P], cov [P, P])`` and,
    optionally, each trajectory's parameters ``theta [N, P]`` (else their per-trajectory MLE), checked
    against the policy model's ``P`` parameters and the ``N`` trajectories."""
    import torch

    flag, P, N = "--known-distribution", model.n_params, demos.n_trajectories
    a = _read_arrays(path, flag, ("mean", "cov", "theta"), ("mean", "cov"))
    what = f"the {P} parameters of the policy model"
    for key, want in (("mean", [P]), ("cov", [P, P]), ("theta", [N, P])):
        if key in a and _shape(a[key]) != want:
            extra = f" ({N} trajectories x {P} parameters)" if key == "theta" else f" ({what})"
            raise DemonstrationError(f"{flag} {path}: {key} has shape {_shape(a[key])}, expected {want}{extra}")
        if key in a and not bool(a[key].isfinite().all()):
            raise DemonstrationError(f"{flag} {path}: {key} holds NaN or infinite values; give finite numbers")
    cov = a["cov"]
    if not bool(torch.isfinite(cov).all()) or not torch.allclose(cov, cov.T, rtol=1e-9, atol=1e-12) or \
            float(torch.linalg.eigvalsh(0.5 * (cov + cov.T))[0]) <= 0:
        raise DemonstrationError(f"{flag} {path}: cov is not a symmetric positive-definite [P, P] matrix; the "
                                 f"experts' covariance must be invertible (SOME-IRL's score is cov^-1 (theta - mean))")
    return a


def expert_gain(path: str, model) -> "torch.Tensor":
    """``--expert-gain FILE``: GIRL's exact policy parameters ``theta [P]``."""
    theta = _read_arrays(path, "--expert-gain", ("theta",), ("theta",))["theta"]
    if _shape(theta) != [model.n_params]:
        raise DemonstrationError(f"--expert-gain {path}: theta has shape {_shape(theta)}, expected "
                                 f"[{model.n_params}] (the {model.n_params} parameters of the policy model)")
    if not bool(theta.isfinite().all()):
        raise DemonstrationError(f"--expert-gain {path}: theta holds NaN or infinite values; give finite numbers")
    return theta
