"""python -m reports merge: results of runs, sweeps, shards and machines combined."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pandas as pd
import pytest

from conftest import SMALL_MAP

BENCH = [sys.executable, "-m", "bench"]
REPORTS = [sys.executable, "-m", "reports"]


def _run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """Two sweeps of the same cells (weak, para on lateral, 3 trials), seeds 0 and 1."""
    root = tmp_path_factory.mktemp("merge")
    for seed in (0, 1):
        r = _run([*BENCH, "-m", "method=weak,para", "dataset=lateral", "trials=3",
                  f"seed={seed}", "save=true", "progress=false", f"out_root={root}",
                  f"hydra.sweep.dir={root / f'seed{seed}'}"])
        assert r.returncode == 0, r.stderr[-2000:]
    return root


def _rows(folder):
    return pd.read_csv(folder / "results.csv", dtype=str, keep_default_na=False)


def test_two_seeds_merge_into_one_table_with_both(sweeps, tmp_path):
    out = tmp_path / "merged"
    r = _run([*REPORTS, "merge", str(sweeps / "seed0"), str(sweeps / "seed1"), "--out",
              str(out)])
    assert r.returncode == 0, r.stderr
    merged = _rows(out)
    a, b = _rows(sweeps / "seed0"), _rows(sweeps / "seed1")
    assert len(merged) == len(a) + len(b) == 12  # 2 methods x 3 trials x 2 seeds
    assert sorted(merged["seed"].unique()) == ["0", "1"]
    key = ["method", "dataset", "seed", "trial", "shape_rms", "config_digest", "run_params"]
    both = pd.concat([a, b])[key].sort_values(key, ignore_index=True)
    assert merged[key].sort_values(key, ignore_index=True).equals(both)
    # every row keeps its machine, and the record of it is in machines.json
    machine = json.loads((sweeps / "seed0" / "0_weak_lateral" / "machine.json").read_text())
    machines = json.loads((out / "machines.json").read_text())
    assert list(machines.values()) == [machine]
    assert set(merged["machine"]) == set(machines)
    # the saved reconstructions came along, each under its own name: a file name carries
    # its cell's config digest, and the seed is part of it
    names = sorted(p.name for s in ("seed0", "seed1")
                   for p in (sweeps / s).rglob("reconstructions/*.npz"))
    assert len(set(names)) == 12
    assert sorted(p.name for p in (out / "reconstructions").glob("*.npz")) == names
    assert not (out / "sources").exists()


def test_a_changed_number_is_refused_naming_both_files(sweeps, tmp_path):
    changed = tmp_path / "changed"
    shutil.copytree(sweeps / "seed0", changed)
    cell = changed / "0_weak_lateral"  # a sweep's rows are merged from its cells
    rows = _rows(cell)
    rows.loc[0, "shape_rms"] = "0.5"
    rows.to_csv(cell / "results.csv", index=False)
    out = tmp_path / "merged"
    r = _run([*REPORTS, "merge", str(sweeps / "seed0"), str(changed), "--out", str(out)])
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line
    assert str(sweeps / "seed0" / "0_weak_lateral" / "results.csv") in line
    assert str(cell / "results.csv") in line and "shape_rms" in line
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["changed"]  # no temporary folder left


def _timed_elsewhere(source, target, node):
    """A copy of `source` as if run on machine `node`: other timings, the same scores."""
    shutil.copytree(source, target)
    for table in target.rglob("results.csv"):
        rows = pd.read_csv(table, dtype=str, keep_default_na=False)
        rows["seconds"] = [repr(float(s) * 2) for s in rows["seconds"]]
        rows.to_csv(table, index=False)
    for path in target.rglob("machine.json"):
        record = json.loads(path.read_text())
        path.write_text(json.dumps(dict(record, node=node)))


def test_timing_rows_of_two_machines_are_kept_apart(sweeps, tmp_path):
    _timed_elsewhere(sweeps / "seed0", tmp_path / "other", "elsewhere")
    out = tmp_path / "merged"
    r = _run([*REPORTS, "merge", str(sweeps / "seed0"), str(tmp_path / "other"), "--out",
              str(out)])
    assert r.returncode == 0, r.stderr
    merged = _rows(out)
    assert len(merged) == 12 and merged["machine"].nunique() == 2
    assert r.stdout.count("kept apart by machine") == 6  # 2 methods x 3 trials
    nodes = {m["node"] for m in json.loads((out / "machines.json").read_text()).values()}
    assert "elsewhere" in nodes and len(nodes) == 2


def test_timing_twice_on_one_machine_is_refused(sweeps, tmp_path):
    _timed_elsewhere(sweeps / "seed0", tmp_path / "again", None)
    for path in (tmp_path / "again").rglob("machine.json"):  # back to the same machine
        shutil.copyfile(sweeps / "seed0" / "0_weak_lateral" / "machine.json", path)
    r = _run([*REPORTS, "merge", str(sweeps / "seed0"), str(tmp_path / "again"), "--out",
              str(tmp_path / "merged")])
    assert r.returncode == 2 and "timed twice on the same machine" in r.stderr


def test_comparison_of_merged_runs_is_the_comparison_of_the_two(sweeps, tmp_path):
    out = tmp_path / "merged"
    weak, para = (sweeps / "seed0" / cell for cell in ("0_weak_lateral", "1_para_lateral"))
    assert _run([*REPORTS, "merge", str(weak), str(para), "--out", str(out)]).returncode == 0
    merged = _run([*REPORTS, "compare", str(out), "--a", "weak", "--b", "para"])
    whole = _run([*REPORTS, "compare", str(sweeps / "seed0"), "--a", "weak", "--b", "para"])
    assert merged.returncode == 0, merged.stderr
    assert merged.stdout == whole.stdout and "| lateral" in merged.stdout


def test_merged_sharded_map_equals_the_unsharded_one(small_map, tmp_path):
    shards = []
    for shard in (0, 1):
        folder = tmp_path / f"shard{shard}"
        r = _run([*BENCH, *SMALL_MAP, "suite.shards=2", f"suite.shard={shard}",
                  "progress=false", f"out_root={tmp_path}", f"hydra.run.dir={folder}"])
        assert r.returncode == 0, r.stderr[-2000:]
        shards.append(str(folder))
    out = tmp_path / "merged"
    assert _run([*REPORTS, "merge", *shards, "--out", str(out)]).returncode == 0
    r = _run([*REPORTS, "map", str(out)])
    assert r.returncode == 0, r.stderr
    assert (out / "map.csv").read_bytes() == (small_map / "map.csv").read_bytes()


def test_merge_needs_two_sources_and_a_new_folder(sweeps, tmp_path):
    r = _run([*REPORTS, "merge", str(sweeps / "seed0"), "--out", str(tmp_path / "m")])
    assert r.returncode == 2 and "two or more" in r.stderr
    r = _run([*REPORTS, "merge", str(sweeps / "seed0"), str(sweeps / "seed1"), "--out",
              str(sweeps / "seed0")])
    assert r.returncode == 2 and "not empty" in r.stderr
