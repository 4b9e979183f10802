"""irl.cli and irl.data on the other data sources: a transitions folder exported as a Minari dataset
and read back gives the same weights as the folder (to 1e-12) by --minari, by --data on the dataset's
folder and through the library; --block C_L selects the hand-made run's C_L episodes; each misuse is
a one-line error (exit status 2) and nothing is written."""
import json
import sys
from pathlib import Path

import pytest
import torch

pytest.importorskip("minari")

from irl import cli  # noqa: E402
from irl.data import Demonstrations  # noqa: E402
from irl.errors import DemonstrationError  # noqa: E402
from irl.experiments.generate import expert_rollouts  # noqa: E402
from irl_helpers import save_buffer  # noqa: E402

from hcgl_torchrl.io.minari import export_run  # noqa: E402
from hcgl_torchrl.io.transitions import write_transitions  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
LQR2 = str(ROOT / "conf" / "irl" / "features" / "lqr2.yaml")
sys.path.insert(0, str(ROOT / "tests" / "hcgl_torchrl"))    # block_run: the hand-made two-level run
from block_run import EXPECTED, block_run  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning:minari.*")


@pytest.fixture(scope="module")
def lqr_run(tmp_path_factory):
    """A 2-D LQR run folder (150 experts, one trajectory each) with its summary.json, exported to Minari."""
    run = tmp_path_factory.mktemp("lqr_run")
    td, _ = expert_rollouts("lqr", 150, seed=0, dim=2)
    save_buffer(td, run)
    (run / "summary.json").write_text(json.dumps({"gamma": 0.9}))
    export_run(run, "hcgl/lqr2-v0", root=run / "minari", expert_by="env")
    return run


def _omega(args, out):
    assert cli.main([*args, "--features", LQR2, "--policy", "diagonal", "--out", str(out)]) == 0
    return json.loads((Path(out) / "reward.json").read_text())


def test_minari_round_trip_recovers_the_folders_weights(lqr_run, tmp_path):
    ref = _omega(["--data", str(lqr_run / "transitions")], tmp_path / "a")
    by_id = _omega(["--minari", "hcgl/lqr2-v0", "--minari-root", str(lqr_run / "minari")], tmp_path / "b")
    by_folder = _omega(["--data", str(lqr_run / "minari" / "hcgl" / "lqr2-v0")], tmp_path / "c")
    w = torch.tensor(ref["reward"]["omega"], dtype=torch.float64)
    assert w.tolist() == pytest.approx([0.3, 0.7], abs=0.05)               # the experts' omega*
    for got in (by_id, by_folder):
        assert (torch.tensor(got["reward"]["omega"], dtype=torch.float64) - w).abs().max() <= 1e-12
        assert got["gamma"] == 0.9 and got["n_experts"] == 150               # gamma from the dataset's metadata
        assert got["n_trajectories"] == ref["n_trajectories"] == 150
    a = Demonstrations.from_buffer(lqr_run / "transitions")
    b = Demonstrations.from_minari("hcgl/lqr2-v0", lqr_run / "minari")
    for k in ("observation", "action", "next_observation", "mask"):
        assert torch.equal(getattr(a, k), getattr(b, k)), k
    assert torch.equal(b.extra["env"], a.extra["env"]) and torch.equal(b.extra["reward"], a.extra["reward"])


def test_block_selection_through_the_loader(tmp_path):
    run = tmp_path / "run"
    write_transitions(run / "transitions", block_run())
    d = Demonstrations.from_buffer(run / "transitions", block="C_L")
    assert d.lengths.tolist() == [len(dec) for _, dec, _, _ in EXPECTED] and d.n_dropped == 2
    assert d.extra["env"].tolist() == [e for e, *_ in EXPECTED]
    assert d.next_observation[1, 2].tolist() == EXPECTED[1][2][2]           # the terminal cycle's input
    with pytest.raises(DemonstrationError, match="drop the renamed keys"):
        Demonstrations.from_buffer(run / "transitions", {"action": ("hcgl", "C_L", "out")}, block="C_L")


def _fails(args, capsys, needle, out):
    assert cli.main([*args, "--features", LQR2, "--gamma", "0.9", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1, err
    assert not Path(out).exists()


def test_misuse_is_a_one_line_error(lqr_run, tmp_path, capsys):
    run = tmp_path / "run"
    write_transitions(run / "transitions", block_run())
    data, root, out = str(run / "transitions"), str(lqr_run / "minari"), tmp_path / "out"
    _fails(["--data", data, "--block", "C_M"], capsys, "the saved blocks are ['C_H', 'C_L']", out)
    _fails(["--data", data, "--block", "C_H"], capsys, "blocks with saved alarms are ['C_L']", out)
    _fails(["--minari", "hcgl/lqr2-v0", "--minari-root", root, "--block", "C_L"], capsys,
           "export them with --block", out)
    _fails(["--minari", "hcgl/none-v0", "--minari-root", root], capsys, "local datasets there: ['hcgl/lqr2-v0']", out)
    _fails(["--data", data, "--minari", "hcgl/lqr2-v0"], capsys, "exactly one of --data FOLDER and --minari", out)
    _fails([], capsys, "exactly one of --data FOLDER and --minari", out)
