"""The pre-folder check of ``python train.py`` / ``python -m hcgl_torchrl.train`` / ``hcgl-train``.

Hydra creates a job's run directory before it calls the task, and reports a composition error
with its own multi-line text.  :func:`precheck` runs first, on the same command line: it composes
the config of every job the command names (one, or each point of a ``-m`` sweep) with Hydra's
compose API and :func:`~hcgl_torchrl.config.validate` s it.  On an error it prints one line to
stderr, ``hcgl_torchrl: config error: <what, where, what is allowed>``, and exits with status 2;
no folder exists yet.  ``HYDRA_FULL_ERROR=1`` raises instead (the full traceback).  Commands that
only inspect (``--help``, ``--hydra-help``, ``--info``, ``--cfg``, ``--shell-completion``) and
``--config-path`` (another primary config) are left to Hydra.
"""
from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

__all__ = ["precheck", "parse_argv", "job_overrides", "MAX_SWEEP_JOBS"]

#: A sweep with more points than this is checked on its first ones only (each costs a composition).
MAX_SWEEP_JOBS = 256

_FLAGS_WITH_VALUE = {"--config-dir": "config_dir", "-cd": "config_dir", "--config-name": "config_name",
                     "-cn": "config_name", "--config-path": "config_path", "-cp": "config_path",
                     "--cfg": "cfg", "-c": "cfg", "--package": "package", "-p": "package",
                     "--info": "info", "-i": "info", "--experimental-rerun": "rerun"}
_INSPECT = {"--help", "-h", "--hydra-help", "--shell-completion", "-sc", "--version", "--resolve"}


def parse_argv(argv: list[str]) -> tuple[dict, list[str]]:
    """``(flags, overrides)`` of a Hydra command line (the flags of ``hydra.main``'s parser)."""
    flags, overrides, i = {}, [], 0
    while i < len(argv):
        a = argv[i]
        name, eq, val = a.partition("=") if a.startswith("--") else (a, "", "")
        if name in ("-m", "--multirun"):
            flags["multirun"] = True
        elif name in ("-r", "--run"):
            flags["run"] = True
        elif name in _INSPECT:
            flags["inspect"] = True
        elif name in _FLAGS_WITH_VALUE:
            key = _FLAGS_WITH_VALUE[name]
            if eq:
                flags[key] = val
            elif key == "info":       # --info takes an optional value
                flags[key] = True
                if i + 1 < len(argv) and not argv[i + 1].startswith("-") and "=" not in argv[i + 1]:
                    i += 1
            elif i + 1 < len(argv):
                flags[key] = argv[i + 1]
                i += 1
        else:
            overrides.append(a)
        i += 1
    return flags, overrides


def job_overrides(overrides: list[str], multirun: bool) -> list[list[str]]:
    """The override list of each job: a ``-m`` sweep (``seed=0,1 agent.c=1,2``) expanded as Hydra's
    basic sweeper does (the cartesian product, in order).  An ``interval(a, b)`` (Optuna's sweeper,
    docs/cluster.md) is checked at its two ends."""
    if not multirun:
        return [overrides]
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import IntervalSweep

    parsed = OverridesParser.create().parse_overrides(overrides)
    axes = []
    for o in parsed:
        key = o.get_key_element()
        if isinstance(o.value(), IntervalSweep):
            axes.append([f"{key}={o.value().start!r}", f"{key}={o.value().end!r}"])
        elif o.is_sweep_override():
            axes.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            axes.append([o.input_line])
    return [list(p) for p in itertools.islice(itertools.product(*axes), MAX_SWEEP_JOBS)]


def _one_line(e: BaseException) -> str:
    """An exception and its causes as one line (Hydra's messages span several)."""
    parts, seen = [], set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        for line in str(e).splitlines():
            line = line.strip()
            if line and not line.startswith(("full_key:", "object_type=", "reference_type=")) and line not in parts:
                parts.append(line)
        e = e.__cause__ or e.__context__
    return " ".join(parts)


def _fail(msg: str) -> None:
    print(f"hcgl_torchrl: config error: {msg}", file=sys.stderr)
    raise SystemExit(2)


def precheck(argv: list[str], conf_dir: Path, config_name: str = "config") -> None:
    """Compose and validate every job of the command line ``argv`` (module docstring)."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from .fields import ConfigError
    from .validation import validate

    flags, overrides = parse_argv(argv)
    if flags.get("inspect") or "cfg" in flags or "info" in flags or "config_path" in flags or "rerun" in flags:
        return
    extra = []
    if "config_dir" in flags:
        d = Path(flags["config_dir"]).expanduser().resolve()
        if not any(o.lstrip("+").startswith("hydra.searchpath=") for o in overrides):
            extra = [f"hydra.searchpath=[file://{d}]"]
    full = os.environ.get("HYDRA_FULL_ERROR") == "1"
    try:
        jobs = job_overrides(overrides, bool(flags.get("multirun")))
        for job in jobs:
            with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
                cfg = compose(config_name=flags.get("config_name", config_name), overrides=[*extra, *job])
            where = f" (job {' '.join(job)})" if len(jobs) > 1 else ""
            try:
                validate(cfg)
            except ConfigError as e:
                if full:
                    raise
                _fail(f"{e}{where}")
    except (HydraException, OmegaConfBaseException) as e:
        if full:
            raise
        _fail(_one_line(e))
