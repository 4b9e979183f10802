"""README.md: its "Build your own graph" example runs as written, and every command of its experiments
table names a config that exists and composes with the overrides it shows."""
import contextlib
import io
import re
import shlex
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _section(title):
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start:end if end >= 0 else None]


def _table_commands():
    return re.findall(r"^\| `python train\.py ([^`]*)` \|", _section("Experiments"), flags=re.M)


def test_example_runs_and_prints_fig_4_1():
    blocks = re.findall(r"```python\n(.*?)```", _section("Build your own graph"), flags=re.S)
    assert len(blocks) == 1, "README.md: the 'Build your own graph' section must hold exactly one python block"
    sys.path.insert(0, str(ROOT))
    out, ns = io.StringIO(), {"__name__": "readme_example"}
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0], "README.md example", "exec"), ns)
    text = out.getvalue()
    # Fig. 4.1's eleven edges, as written in the thesis figure (kind, source, destination)
    edges = re.findall(r"^  (data|reward|alarm)\s+(\S+)\s+(\S+)\s+\d+$", text, flags=re.M)
    assert sorted(edges) == sorted([
        ("data", "state", "C_H"), ("data", "state", "phi"), ("data", "C_H", "phi"), ("data", "phi", "C_L"),
        ("data", "C_L", "action"), ("data", "phi", "R_L"), ("reward", "R_L", "C_L"), ("data", "reward", "R_H"),
        ("alarm", "C_L", "R_H"), ("reward", "R_H", "C_H"), ("alarm", "C_L", "C_H")])
    assert re.findall(r"^epoch (\d+): ", text, flags=re.M) == ["1", "2"]
    res = ns["res"]
    assert res.J.shape == (2,)                        # one J per run
    # ship small: reward -1 per step, -100 on leaving the field, gamma 0.99 -> J in [-100, 0]
    assert bool(((res.J >= -100 - 1e-9) & (res.J <= 0)).all())
    assert torch.isfinite(res.L).all() and bool((res.L >= 1).all())


def test_table_commands_name_existing_configs():
    cmds = _table_commands()
    assert len(cmds) >= 10, "README.md: the experiments table lost its rows"
    for cmd in cmds:
        names = re.findall(r"\+exp=(\S+)", cmd)
        assert len(names) == 1, f"README.md table: {cmd!r} must name exactly one +exp="
        assert (ROOT / "conf" / "exp" / f"{names[0]}.yaml").is_file(), \
            f"README.md table: conf/exp/{names[0]}.yaml does not exist (command {cmd!r})"


@pytest.mark.parametrize("cmd", _table_commands())
def test_table_command_composes(cmd):
    import hcgl_torchrl.config.store  # noqa: F401  (the settings dataclasses in Hydra's ConfigStore)

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=shlex.split(cmd))
    for arg in shlex.split(cmd):
        key, value = arg.split("=", 1)
        if "." in key and not key.startswith("+"):     # a dotted override must land where the table says
            node = cfg
            for part in key.split("."):
                node = node[part]
            assert str(node).lower() == value.lower(), f"README.md table: {arg} composed to {node!r}"
