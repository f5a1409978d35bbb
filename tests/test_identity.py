"""Run identity: what enters a row's config digest, what a refused resume names, and how
the reports keep rows of one label but different identities apart."""
from __future__ import annotations

import logging

import numpy as np
import pandas as pd
import pytest

from bench import records
from bench.records import Record, ResultsFile, differences, identity, sequence_digest
from bench.types import ConfigError, Sequence, Truth
from reports.pages.report import combine
from reports.results import load_results
from reports.tables import summary_table
from reports.testing import fixed_results

METHOD = {"f": None}
DATASET = {"noise": 1.0, "frames": 11, "root": "data", "max_bytes": None}
RUN = {"missing": "block", "ml_bound": False, "timeout": None, "data": None}


def digest(method=METHOD, dataset=DATASET, seed=0, run=RUN) -> str:
    return identity(method, dataset, seed, run)["config_digest"]


def test_the_digest_follows_what_changes_numbers():
    base = digest()
    assert len(base) == 16 and base == digest(dict(METHOD), dict(DATASET))
    assert digest(seed=1) != base
    assert digest(method={"f": 900}) != base
    assert digest(dataset={**DATASET, "noise": 2.0}) != base
    assert digest(run={**RUN, "missing": "complete"}) != base
    assert digest(run={**RUN, "data": "0123abcd"}) != base
    # where the data lives and the file-size limit do not change a row
    assert digest(dataset={**DATASET, "root": "elsewhere", "max_bytes": "2G"}) == base


def record(**changes) -> Record:
    fields = dict(method="para", dataset="christy", trial=0, seed=0, method_params=METHOD,
                  dataset_params=DATASET, version="0.1.0", commit="abc")
    fields.update(changes)
    return Record(**fields, **identity(fields["method_params"], fields["dataset_params"],
                                       fields["seed"], RUN))


def test_differences_name_each_changed_setting():
    a = record().row()
    assert differences(a, record(seed=7).row()) == "seed 0 (this run: 7)"
    assert differences(a, record(method_params={"f": 900}).row()) == \
        "method.f null (this run: 900)"
    text = differences(a, record(dataset_params={**DATASET, "root": "x", "frames": 5},
                                 commit="def").row())
    assert text == "dataset.frames 11 (this run: 5), the code version 0.1.0 abc (this run: " \
                   "0.1.0 def)"


def test_done_counts_only_rows_of_the_same_identity(tmp_path):
    results = ResultsFile(tmp_path / "results.csv")
    for k in range(3):
        results.append(record(trial=k))
    results.append(record(dataset="other", trial=0, seed=5))  # another cell: not in the way
    assert results.done(record()) == {0, 1, 2}
    assert results.done(record(method="weak")) == set()
    with pytest.raises(ConfigError, match=r"rows of para on christy were made with seed 0 "
                                          r"\(this run: 3\); .*start a fresh folder"):
        results.done(record(seed=3))
    # a run without resume=true would append its trials to these: refused too
    with pytest.raises(ConfigError, match="already holds rows of para on christy; add "
                                          "resume=true"):
        results.done(record(), resume=False)
    assert results.done(record(method="weak"), resume=False) == set()


def table_with(identities: list[dict]) -> pd.DataFrame:
    """fixed_results() with the identity columns, one dict of them per para row."""
    df = fixed_results()
    df["config_digest"], df["version"], df["commit"] = "aaaa1111bbbb2222", "0.1.0", "c0ffee"
    para = df.index[(df["method"] == "para") & (df["dataset"] == "christy[D=3]")]
    for i, values in zip(para, identities):
        for k, v in values.items():
            df.loc[i, k] = v
    return df


def test_one_label_of_two_configs_is_shown_as_two(tmp_path, caplog):
    other = {"config_digest": "ffff0000eeee9999"}
    table_with([{}, {}, other, other, other]).to_csv(tmp_path / "results.csv", index=False)
    with caplog.at_level(logging.WARNING, logger="reports.results"):
        df = load_results(tmp_path / "results.csv")
    summary = summary_table(df)
    christy = summary[summary["dataset"] == "christy[D=3]"]
    assert christy["method"].tolist() == ["para (config aaaa1111)", "para (config ffff0000)",
                                          "affine_iterative"]
    assert christy["trials"].tolist() == [2, 3, 5]
    assert "para on christy[D=3] holds rows made with 2 different configs" in caplog.text
    assert summary[summary["dataset"] == "dino"]["method"].tolist() == ["para"]


def test_one_label_of_two_code_versions_is_shown_as_two(tmp_path):
    table_with([{"commit": "0123456789abcdef"}]).to_csv(tmp_path / "results.csv", index=False)
    df = load_results(tmp_path / "results.csv")
    christy = df[df["dataset"] == "christy[D=3]"]
    assert christy["method"].unique().tolist() == ["para (code 0123456789)", "para (code c0ffee)",
                                                   "affine_iterative"]


def test_a_combined_sweep_keeps_rows_and_tells_identities_apart(tmp_path):
    df = table_with([])
    for cell, digest_ in ((0, "aaaa1111bbbb2222"), (1, "9999888877776666")):
        (tmp_path / f"{cell}_para").mkdir()
        df.assign(config_digest=digest_).to_csv(tmp_path / f"{cell}_para" / "results.csv",
                                                index=False)
    combine(tmp_path)
    combined = pd.read_csv(tmp_path / "results.csv", dtype=str, keep_default_na=False)
    assert len(combined) == 2 * len(df) and set(combined["method"]) == {"para",
                                                                         "affine_iterative"}
    summary = (tmp_path / "summary.md").read_text()
    for label in ("para (config aaaa1111)", "para (config 99998888)",
                  "affine_iterative (config aaaa1111)"):
        assert f"| {label} " in summary, summary


class Git:
    """Stands in for records.git_output: what `rev-parse HEAD` and `diff HEAD` print."""

    def __init__(self, head: bytes | None, diff: bytes = b""):
        self.head, self.diff = head, diff

    def __call__(self, *args):
        if self.head is None:
            return None  # no git on the machine
        return self.head if args[0] == "rev-parse" else self.diff


@pytest.mark.parametrize("diff", [b"", b"-a\n+b\n"], ids=["clean", "dirty"])
def test_the_code_version_sees_a_dirty_tree(monkeypatch, diff):
    def commit(head, changes):
        monkeypatch.setattr(records, "git_output", Git(head, changes))
        return records.git_commit.__wrapped__()

    sha = "0123456789abcdef0123456789abcdef01234567"
    version = commit(sha.encode() + b"\n", diff)
    if not diff:
        assert version == sha
    else:
        assert version.startswith(sha + "+dirty.") and len(version) == 40 + 7 + 12
        assert commit(sha.encode(), diff) == version  # the same edits: the same version
        assert commit(sha.encode(), diff + b"+c\n") != version
    assert commit(None, b"") == ""


def test_the_data_digest_sees_every_array_of_the_input():
    rng = np.random.default_rng(0)
    tracks, points = rng.normal(size=(3, 5, 2)), rng.normal(size=(5, 3))
    images = tracks + 0.1
    base = sequence_digest(Sequence("s", tracks, truth=Truth(points, images=images)))
    assert sequence_digest(Sequence("s", tracks, truth=Truth(points, images=images))) == base
    moved = images.copy()
    moved[0, 0, 0] += 1e-9  # only the image truth (tracks_true) differs
    assert sequence_digest(Sequence("s", tracks, truth=Truth(points, images=moved))) != base
    assert sequence_digest(Sequence("s", tracks, truth=Truth(points))) != base
    assert sequence_digest(Sequence("s", tracks + 1e-9, truth=Truth(points, images=images))) != base
