"""hcgl_torchrl.runtime.merge on hand-made run directories whose metrics are known: the merged files
hold every run once, renumbered as the shards' runs of the experiment, with the summary's statistics
computed by hand; refusals name the directory and the key; the inputs are never modified."""
import hashlib
import json
import statistics

import pytest
import yaml

from hcgl_torchrl.runtime.merge import MergeError, main, merge

BASE = {"name": "toy", "seed": 0, "runs": 4, "threads": 1, "progress": False, "resume": None,
        "shard": {"index": 0, "count": 2}, "trainer": {"epochs": 1, "eval_episodes": 3}}


def make_run(path, rows, config=None, summary=True, **over):
    """A run directory as train.py leaves it: ``rows`` are metrics.csv's lines after the header."""
    path.mkdir(parents=True)
    cfg = json.loads(json.dumps(BASE))
    for k, v in over.items():
        node = cfg
        *head, last = k.split("__")
        for h in head:
            node = node[h]
        node[last] = v
    (path / "config.yaml").write_text(yaml.safe_dump(config or cfg))
    (path / "metrics.csv").write_text("run,epoch,J,L,C_H/grad_norm\n" + "\n".join(rows) + "\n")
    if summary:
        (path / "summary.json").write_text(json.dumps({"name": "toy", "runs": 2, "gamma": 0.99, "wall_s": 10.0,
                                                       "cpu_s": 9.5, "env_steps": 1000}))
    return path


@pytest.fixture
def shards(tmp_path):
    a = make_run(tmp_path / "a", ["0,0,-10,50,", "1,0,-12,60,", "0,1,-1.5,20,0.25", "1,1,-2.5,30,0.5"])
    b = make_run(tmp_path / "b", ["0,0,-11,55,", "1,0,-13,65,", "0,1,-3,40,1", "1,1,-7,45,2"], shard__index=1)
    return a, b


def digest(*dirs):
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for d in dirs for p in sorted(d.rglob("*"))
            if p.is_file()}


def test_merged_files_hold_every_run_once(shards, tmp_path, capsys):
    a, b = shards
    before = digest(a, b)
    assert main([str(b), str(a), "--out", str(tmp_path / "m")]) == 0     # order of the arguments does not matter
    assert digest(a, b) == before                                        # inputs untouched
    m = tmp_path / "m"
    assert (m / "metrics.csv").read_text().splitlines() == [
        "run,epoch,J,L,C_H/grad_norm",
        "0,0,-10,50,", "1,0,-12,60,", "2,0,-11,55,", "3,0,-13,65,",
        "0,1,-1.5,20,0.25", "1,1,-2.5,30,0.5", "2,1,-3,40,1", "3,1,-7,45,2"]
    s = json.loads((m / "summary.json").read_text())
    final_j, final_l = [-1.5, -2.5, -3, -7], [20, 30, 40, 45]
    assert s["runs"] == 4 and s["epochs"] == 1 and s["gamma"] == 0.99
    f = s["final"]
    assert f["J_mean"] == pytest.approx(-3.5) and f["J_std"] == pytest.approx(statistics.stdev(final_j))
    assert f["L_mean"] == pytest.approx(33.75) and f["L_std"] == pytest.approx(statistics.stdev(final_l))
    assert s["curve_J_mean"] == [-11.5, -3.5]
    assert (s["env_steps"], s["wall_s"], s["cpu_s"]) == (2000, 10.0, 19.0)   # summed steps, max wall, summed CPU
    assert s["merged_from"] == [str(a), str(b)]
    parts = json.loads((m / "merge.json").read_text())["sources"]
    assert [(p["generator_seed"], p["runs"]) for p in parts] == [(0, [0, 1]), (1_000_000, [2, 3])]
    assert (m / "J.png").read_bytes()[:4] == b"\x89PNG" and (m / "L.png").read_bytes()[:4] == b"\x89PNG"
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith(f"toy: 4 runs merged into {m}: final J -3.50 +- {statistics.stdev(final_j):.2f}")


def test_seeds_of_unsharded_runs_merge_in_seed_order(tmp_path):
    one = {**BASE, "shard": {"index": 0, "count": 1}}
    b = make_run(tmp_path / "s7", ["0,0,-4,1,", "0,1,-2,1,"], config={**one, "seed": 7})
    a = make_run(tmp_path / "s3", ["0,0,-6,1,", "0,1,-8,1,"], config={**one, "seed": 3})
    s = merge([b, a], tmp_path / "m")
    # a statistic with no value in any run is no column
    assert (tmp_path / "m" / "metrics.csv").read_text().splitlines() == [
        "run,epoch,J,L", "0,0,-6,1", "1,0,-4,1", "0,1,-8,1", "1,1,-2,1"]
    assert s["final"]["J_mean"] == pytest.approx(-5.0)


@pytest.mark.parametrize("over,key", [({"trainer__eval_episodes": 5}, "trainer.eval_episodes"),
                                      ({"shard__count": 4}, "shard.count"), ({"name": "other"}, "name")])
def test_configs_that_differ_in_more_than_the_seed_are_refused(shards, tmp_path, over, key):
    a, _ = shards
    c = make_run(tmp_path / "c", ["0,0,-1,1,", "1,0,-1,1,", "0,1,-1,1,", "1,1,-1,1,"], shard__index=1, **over)
    with pytest.raises(MergeError, match=rf"{c}/config.yaml differs .* in `{key}`"):
        merge([a, c], tmp_path / "m")
    assert not (tmp_path / "m").exists()


def test_overlapping_runs_are_refused(shards, tmp_path, capsys):
    a, b = shards
    a2 = make_run(tmp_path / "a2", ["0,0,-1,1,", "1,0,-1,1,", "0,1,-1,1,", "1,1,-1,1,"])
    assert main([str(a), str(b), str(a2), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "hold the same runs (generator seed 0, shard 0)" in err
    # shard 1 of seed 0 and shard 0 of seed 1_000_000 are seeded alike: the same runs too
    c = make_run(tmp_path / "c", ["0,0,-1,1,", "1,0,-1,1,", "0,1,-1,1,", "1,1,-1,1,"], seed=1_000_000)
    with pytest.raises(MergeError, match="generator seed 1000000"):
        merge([b, c], tmp_path / "m")


def test_unfinished_runs_and_bad_out_are_refused(shards, tmp_path):
    a, b = shards
    short = make_run(tmp_path / "short", ["0,0,-1,1,", "1,0,-1,1,"], shard__index=1)
    with pytest.raises(MergeError, match=rf"{short}'s metrics.csv ends at epoch 0, another's at 1: finish it with"):
        merge([a, short], tmp_path / "m")
    nosum = make_run(tmp_path / "nosum", ["0,0,-1,1,", "1,0,-1,1,"], shard__index=1, summary=False)
    with pytest.raises(MergeError, match=rf"{nosum} has no summary.json \(the run has not finished"):
        merge([a, nosum], tmp_path / "m")
    with pytest.raises(MergeError, match="is .* or inside or around it"):
        merge([a, b], a / "merged")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(MergeError, match="already holds files"):
        merge([a, b], tmp_path / "full")
    assert not (a / "merged").exists()


def test_a_missing_shard_is_said(shards, tmp_path, capsys):
    a, _ = shards
    assert main([str(a), "--out", str(tmp_path / "m")]) == 0
    assert json.loads((tmp_path / "m" / "merge.json").read_text())["missing_shards"] == [1]
    assert capsys.readouterr().out.splitlines()[-1].endswith("(epoch 1); missing shards [1]")
