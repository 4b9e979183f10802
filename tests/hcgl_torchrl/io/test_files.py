"""hcgl_torchrl.io.files: a write lands whole or not at all; an interrupted one keeps the old file."""
import pytest

from hcgl_torchrl.io.files import atomic_write_bytes, atomic_write_text


def test_writes_replace_the_file_and_leave_no_temporary(tmp_path):
    p = atomic_write_text(tmp_path / "a" / "b" / "summary.json", "{}\n")
    assert p.read_text() == "{}\n"
    atomic_write_bytes(p, b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01" and sorted(x.name for x in p.parent.iterdir()) == ["summary.json"]
    atomic_write_text(p, "é")
    assert p.read_bytes() == b"\xc3\xa9"   # UTF-8


def test_an_interrupted_write_keeps_the_previous_content(tmp_path, monkeypatch):
    p = atomic_write_text(tmp_path / "reward.json", "old")

    def killed(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr("hcgl_torchrl.io.files.os.replace", killed)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(p, "new")
    assert p.read_text() == "old" and (tmp_path / "reward.json.tmp").read_text() == "new"
