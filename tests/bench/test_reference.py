"""``bench.reference``: the two command lines it alternates and its error for a missing reference."""
import sys

import pytest

from bench import reference


def test_a_missing_reference_is_one_line_that_names_the_fix(tmp_path):
    with pytest.raises(SystemExit, match=r"no reference script at .*nope\.py; pass --reference PATH"):
        reference.reference_path(tmp_path / "nope.py")


def test_the_alternated_commands(tmp_path):
    ref = tmp_path / "hcgl_batched.py"
    ref.write_text("")
    main, other = reference.commands(6, reference.reference_path(ref), tmp_path, 1, ["trainer.idle_after_quota=true"])
    assert main == [sys.executable, "train.py", "+exp=ship_steering_small", "trainer.epochs=6",
                    f"hydra.run.dir={tmp_path / 'main_1'}", "progress=false", "trainer.idle_after_quota=true"]
    assert other == [sys.executable, str(ref.resolve()), "--mode", "async", "--R", "20", "--epochs", "6",
                     "--threads", "1", "--out", str(tmp_path / "reference_1.json")]


def test_counts_must_be_positive(capsys, tmp_path):
    ref = tmp_path / "hcgl_batched.py"
    ref.write_text("")
    with pytest.raises(SystemExit):
        reference.main(["--reference", str(ref), "--pairs", "0"])
    assert "--pairs must be a positive int" in capsys.readouterr().err
