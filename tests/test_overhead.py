"""What keeps a suite's own cost small: the reference timing's length (on a fake clock),
objects and recorded sequences kept per config, the report's plots."""
import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from bench import runner
from bench.types import ConfigError, Sequence
from reports.plots import swept_parameters, write_plots
from reports.testing import Cell, synthetic_results


def test_the_reference_lasts_a_share_of_the_trial(monkeypatch):
    clock = {"t": 0.0, "calls": 0}

    def reference():  # each call takes 1 ms of the fake clock
        clock["t"] += 0.001
        clock["calls"] += 1

    monkeypatch.setattr(runner.time, "perf_counter", lambda: clock["t"])
    monkeypatch.setattr(runner, "_reference", reference)
    assert runner.reference_seconds(0.5) == pytest.approx(0.001)
    assert clock["calls"] == 50  # REF_SHARE 0.1 of a 0.5 s trial, not a 20 ms cap
    clock["calls"] = 0
    assert runner.reference_seconds(1e-5) == pytest.approx(0.001)
    assert clock["calls"] == 2  # a trial shorter than two calls still gets two


def test_a_suite_builds_each_config_once(tmp_path):
    built = {}
    a = OmegaConf.create({"_target_": "datasets.synthetic.Approach", "noise": 1.0})
    b = OmegaConf.create({"_target_": "datasets.synthetic.Approach", "noise": 2.0})
    first = runner.build_once(a, "dataset 'x'", built)
    assert runner.build_once(OmegaConf.create(OmegaConf.to_container(a)), "dataset 'y'",
                             built) is first
    assert runner.build_once(b, "dataset 'x'", built) is not first
    assert runner.build_once(a, "dataset 'x'", None) is not first  # no cache: a new one
    bad = OmegaConf.create({"_target_": "datasets.synthetic.Approach", "nosuch": 1.0})
    for _ in range(2):  # a failure is raised each time, never kept
        with pytest.raises(ConfigError):
            runner.build_once(bad, "dataset 'x'", built)
    assert len(built) == 2


def test_sweep_plots_are_for_parameters_swept_within_a_config(tmp_path):
    cells = [Cell("para", f"christy[noise={s}]", dataset_params={"noise": s, "frames": 9})
             for s in (0.5, 1.0)]
    cells += [Cell("para", "approach", dataset_params={"noise": 1.0, "frames": 11})]
    df = synthetic_results(cells, 4, np.random.default_rng(0))
    # frames differs only between two datasets; noise within christy
    assert swept_parameters(df) == ["dataset.noise"]
    titles = [p.title for p in write_plots(df, tmp_path)]
    assert titles[-1] == "error against dataset.noise" and len(titles) == 4


def test_many_datasets_are_pooled_per_config(tmp_path):
    cells = [Cell(m, f"hopkins[sequence=s{i}]", dataset_params={"sequence": f"s{i}"})
             for i in range(40) for m in ("weak", "symmetric")]
    cells += [Cell("weak", "approach")]
    df = synthetic_results(cells, 1, np.random.default_rng(0))
    plots = write_plots(df, tmp_path)
    assert [(p.title, p.dataset) for p in plots] == [
        ("hopkins (40 datasets pooled): shape_rms_mirror per method", "hopkins[sequence=s0]"),
        ("approach: shape_rms_mirror per method", "approach")]
    assert all(json.loads(v) for v in df["dataset_params"][:-1])


class Recorded:
    """A dataset that is not stochastic and counts its reads."""

    stochastic = False

    def __init__(self, points=50):
        self.reads, self.points = 0, points

    def sequence(self, rng):
        self.reads += 1
        return Sequence("r", np.zeros((4, self.points, 2)))


def test_a_suite_reads_a_recorded_sequence_once_and_hands_out_copies(monkeypatch):
    built, data = {}, Recorded()
    a, b = (runner.first_sequence(data, 0, built) for _ in range(2))
    assert data.reads == 1 and a is not b and a.tracks is not b.tracks
    a.tracks[0, 0, 0] = 7.0  # a method writing into its input does not reach the next cell
    assert runner.first_sequence(data, 0, built).tracks[0, 0, 0] == 0.0
    runner.first_sequence(data, 1, built)  # another seed: read again
    assert data.reads == 2
    runner.first_sequence(data, 0, None)  # no suite cache: read
    assert data.reads == 3
    monkeypatch.setattr(runner, "KEPT_BYTES", 2 * 4 * 50 * 2 * 8)  # room for two
    big = Recorded()
    for _ in range(2):
        runner.first_sequence(big, 0, built)
    assert big.reads == 2  # a third would not fit: read each time
    generated = Recorded()
    generated.stochastic = True
    for _ in range(2):
        runner.first_sequence(generated, 0, built)
    assert generated.reads == 2
