"""What keeps a suite's own cost small: the reference timing's length (on a fake clock),
objects kept per config, a dataset's trial data made once for its methods, the report's
plots."""
import json

import numpy as np
import pytest
from omegaconf import OmegaConf

import pandas as pd

from bench import cache as cache_module
from bench import records, runner
from bench.app import compose_method
from bench.shards import data_groups, shard_cells
from bench.cache import SuiteCache
from bench.records import TIMINGS, ResultsFile
from bench.runner import run_cell
from bench.types import ConfigError, Sequence
from methods.completion import Completion
from matplotlib.figure import Figure
from reports.pages.plots import log_axis, swept_parameters, write_plots
from reports.testing import Cell, synthetic_results


def test_the_reference_lasts_a_share_of_the_trial(monkeypatch):
    clock = {"t": 0.0, "calls": 0}

    def reference():  # each call takes 1 ms of the fake clock
        clock["t"] += 0.001
        clock["calls"] += 1

    monkeypatch.setattr(runner.time, "perf_counter", lambda: clock["t"])
    monkeypatch.setattr(runner, "_reference", reference)
    assert runner.reference_seconds(0.5) == pytest.approx(0.001)
    assert clock["calls"] == 25  # REF_SHARE 0.05 of a 0.5 s trial, not a 20 ms cap
    clock["calls"] = 0
    assert runner.reference_seconds(1e-5) == pytest.approx(0.001)
    assert clock["calls"] == 2  # a trial shorter than two calls still gets two


def test_a_suite_syncs_its_results_at_most_once_a_second_and_at_its_end(tmp_path,
                                                                        monkeypatch):
    clock, synced = {"t": 100.0}, []
    monkeypatch.setattr(records.time, "monotonic", lambda: clock["t"])
    monkeypatch.setattr(records.os, "fsync", synced.append)
    plain, suite = ResultsFile(tmp_path / "a.csv"), ResultsFile(tmp_path / "b.csv", 1.0)
    for f in (plain, suite):
        f.path.write_text("x\n")
    for t in (100.0, 100.4, 100.9, 101.0, 101.5):  # a cell ends at each of these times
        clock["t"] = t
        plain.sync()
        suite.sync()
    # plain: 5 cells, 5 fsyncs; suite: at 100.0 and 101.0, 1 s after the first
    assert len(synced) == 5 + 2
    suite.sync(force=True)  # the suite's end, 0.5 s after its last fsync
    assert len(synced) == 8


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


def test_a_plain_config_is_called_directly_and_builds_what_instantiate_builds():
    from hydra.utils import instantiate

    node = OmegaConf.create({"_target_": "datasets.synthetic.Approach", "noise": 2.0,
                             "frames": 7})
    assert vars(runner.build(node, "dataset 'x'")) == vars(instantiate(node, _convert_="all"))
    nested = OmegaConf.create({"_target_": "builtins.dict",
                               "inner": {"_target_": "builtins.list"}})
    assert runner.build(nested, "x") == {"inner": []}  # instantiate's recursion
    missing = OmegaConf.create({"_target_": "datasets.synthetic.Approach", "noise": "???"})
    with pytest.raises(ConfigError, match="`noise` must be given"):
        runner.build(missing, "dataset 'x'")
    with pytest.raises(ConfigError, match=r"^cannot import module 'datasets.nosuch' "
                                          r"\(_target_ datasets.nosuch.Thing\): the package "
                                          r"'datasets' \(.*\) has no such module$"):
        runner.build(OmegaConf.create({"_target_": "datasets.nosuch.Thing"}), "dataset 'x'")


def test_sweep_plots_are_for_parameters_swept_within_a_config(tmp_path):
    cells = [Cell("para", f"christy[noise={s}]", dataset_params={"noise": s, "frames": 9})
             for s in (0.5, 1.0)]
    cells += [Cell("para", "approach", dataset_params={"noise": 1.0, "frames": 11})]
    df = synthetic_results(cells, 4, np.random.default_rng(0))
    # frames differs only between two datasets; noise within christy
    assert swept_parameters(df) == ["dataset.noise"]
    titles = [p.title for p in write_plots(df, tmp_path)]
    assert titles[-1] == "error against dataset.noise" and len(titles) == 4


def test_a_log_axis_is_labelled_with_plain_numbers_without_mathtext():
    fig = Figure()
    ax = fig.subplots()
    ax.plot([1, 2], [0.03, 0.6])
    log_axis(ax, "y")
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.get_yticklabels(minor=False)
              + ax.get_yticklabels(minor=True) if t.get_text()]
    assert "0.1" in labels and all("$" not in t for t in labels), labels
    assert all(float(t) > 0 for t in labels)  # plain numbers, each a tick's value
    assert ax.get_yscale() == "log"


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

    def sequence(self, rng=None):
        self.reads += 1
        return Sequence("r", np.zeros((4, self.points, 2)))


def test_a_suite_makes_a_trials_sequence_once_per_dataset_and_hands_out_copies(monkeypatch):
    cache, data, other = SuiteCache(), Recorded(), Recorded()
    a, b = (cache.sequence(data, 0, 0, data.sequence) for _ in range(2))
    assert data.reads == 1 and a is not b and a.tracks is not b.tracks
    a.tracks[0, 0, 0] = 7.0  # a method writing into its input does not reach the next cell
    assert cache.sequence(data, 0, 0, data.sequence).tracks[0, 0, 0] == 0.0
    cache.sequence(data, 0, 1, data.sequence)  # another trial: made
    cache.sequence(data, 1, 0, data.sequence)  # another seed: made
    assert data.reads == 3
    cache.sequence(other, 0, 0, other.sequence)  # another dataset: the first one's are gone
    cache.sequence(data, 0, 0, data.sequence)
    assert (data.reads, other.reads) == (4, 1)
    monkeypatch.setattr(cache_module, "KEPT_BYTES", 2 * 4 * 50 * 2 * 8)  # room for two
    big, small = SuiteCache(), Recorded()
    for trial in (0, 1, 2, 2):
        big.sequence(small, 0, trial, small.sequence)
    assert small.reads == 4  # the third does not fit: made each time


def test_equal_tracks_are_completed_once_and_each_cell_gets_its_own_filled_tracks():
    cache, data = SuiteCache(), Recorded()
    tracks = np.arange(4 * 50 * 2, dtype=float).reshape(4, 50, 2)
    tracks[1, 3] = np.nan
    made = []

    def make(t):
        made.append(t)
        return Completion(np.nan_to_num(t), 0.5, 3, True, 1, np.array([0.5]))

    cache.sequence(data, 0, 0, data.sequence)  # the dataset whose trial data are kept
    first, made_in = cache.complete(tracks, make)
    second, again = cache.complete(tracks.copy(), make)  # equal content, another array
    assert len(made) == 1 and first.tracks is not second.tracks
    assert again == made_in > 0  # each caller is charged the one making's time
    first.tracks[0, 0, 0] = -1.0
    assert cache.complete(tracks, make)[0].tracks[0, 0, 0] == 0.0
    changed = tracks.copy()
    changed[2, 7, 1] += 1e-9  # any change of an entry: completed again
    cache.complete(changed, make)
    assert len(made) == 2
    cache.sequence(Recorded(), 0, 0, Recorded().sequence)  # another dataset: forgotten
    cache.complete(tracks, make)
    assert len(made) == 3


def test_a_grid_points_cells_form_one_group_across_blocks_and_shards_keep_groups_whole():
    cells = [(["method=para", "dataset=grid", "dataset.noise=0.5", "missing=complete"], 8, False),
             (["method=weak", "dataset=grid", "dataset.noise=0.5", "missing=complete"], 8, False),
             (["method=para", "dataset=grid", "dataset.noise=2", "missing=complete"], 8, False),
             (["method=colmap", "dataset=grid", "dataset.noise=0.5", "missing=complete",
               "method.mode=bound"], 8, False)]
    groups = data_groups(cells)
    assert groups == [[cells[0], cells[1], cells[3]], [cells[2]]]
    assert sorted([shard_cells(cells, 2, 0), shard_cells(cells, 2, 1)]) == sorted(
        [[groups[0]], [groups[1]]])
    assert shard_cells(cells, 1, None) == groups
    with pytest.raises(ConfigError, match="from 1 to 2 "):
        shard_cells(cells, 3, 0)


def test_shards_share_a_grids_points_whatever_their_order():
    # the default map's grid: a shard must not get the same values of the inner axes
    noise, missing = (0.1, 0.5, 2, 6), (0, 0.25, 0.5)
    cells = [(["method=para", "dataset=grid", f"dataset.offset={o}", f"dataset.noise={n}",
               f"dataset.missing={m}"], 8, False)
             for o in (0, 0.1, 0.25, 0.5) for n in noise for m in missing]
    shards = [shard_cells(cells, 2, s) for s in (0, 1)]
    assert sorted(g for s in shards for g in s) == sorted(data_groups(cells))  # a partition
    assert shards == [shard_cells(cells, 2, s) for s in (0, 1)]  # the same on every call
    for s in shards:  # each in the suite's order
        assert s == [g for g in data_groups(cells) if g in s]
        assert abs(len(s) - 24) <= 1
        # most (noise, missing) pairs in both shards; dealt in the suite's order, each of
        # the 12 would be in one shard only (the pair decides the parity of its index)
        pairs = {tuple(o.split("=")[1] for o in g[0][0][3:]) for g in s}
        assert len(pairs) >= 9, sorted(pairs)


def test_a_cell_with_the_suites_cache_records_what_it_records_alone(tmp_path):
    """The shared sequences and completions change no number: two cells on a grid point
    with missing entries, run with one cache and each without one."""
    from hydra import compose, initialize_config_module

    import bench.__main__  # noqa: F401 - the config's resolvers

    def rows(path):
        return pd.read_csv(path).drop(columns=list(TIMINGS))

    cache = SuiteCache()
    with initialize_config_module("bench.conf", version_base="1.3"):
        for method in ("para", "symmetric"):
            cfg = compose(config_name="config", overrides=[
                f"method={method}", "dataset=grid", "dataset.missing=0.5", "trials=3",
                "missing=complete", "progress=false"])
            for name, shared in (("alone", None), ("shared", cache)):
                run_cell(cfg, method, "grid", ResultsFile(tmp_path / f"{name}.csv"), tmp_path,
                         compose_method, shared)
    alone, shared = rows(tmp_path / "alone.csv"), rows(tmp_path / "shared.csv")
    assert len(alone) == 6
    pd.testing.assert_frame_equal(alone, shared)
    assert (alone["completion_px"] > 0).all()  # the completion ran


def test_a_trial_records_its_preparation_and_each_method_is_charged_the_completion(
        monkeypatch):
    from datasets.synthetic import Approach
    from methods import completion
    from methods.orthographic import Orthographic

    clock = {"t": 0.0}

    def advance(seconds):
        clock["t"] += seconds

    def complete(tracks):  # the completion takes 2 s of the fake clock
        advance(2.0)
        return Completion(np.nan_to_num(tracks), 0.5, 3, True, 1, np.array([0.5]))

    class Slow(Orthographic):  # the method's call takes 4 s
        def reconstruct(self, sequence):
            advance(4.0)
            return super().reconstruct(sequence)

    monkeypatch.setattr(runner.time, "perf_counter", lambda: clock["t"])
    monkeypatch.setattr(runner, "_reference", lambda: advance(0.1))
    monkeypatch.setattr(completion, "complete", complete)
    seq = Approach(frames=6, points=20).sequence(np.random.default_rng(0))
    seq.tracks[1, 3] = np.nan
    cache, records = SuiteCache(), []
    for method in ("orthographic", "weak"):  # two methods on the same trial
        started = clock["t"]
        advance(1.0)  # making the sequence, which the caller times from `started`
        record, _ = runner.run_trial(Slow(), seq, dict(method=method, dataset="d", trial=0,
                                                       seed=0), "complete", reference=True,
                                     cache=cache, started=started)
        records.append(record)
    first, second = records
    assert first.status == "ok" and first.seconds == pytest.approx(4.0)
    # the reference: calls of 0.1 s until a tenth of the 4 s trial has passed
    assert first.ref_seconds == pytest.approx(0.1)
    # preparation: the sequence (1 s) and the completion (2 s), not the call or reference
    assert first.prepare_seconds == pytest.approx(3.0)
    assert first.completion_seconds == pytest.approx(2.0)
    # the second method gets the kept completion: it did not wait for it, but is charged
    assert second.prepare_seconds == pytest.approx(1.0)
    assert second.completion_seconds == pytest.approx(2.0)
    df = pd.DataFrame([r.row() for r in records]).replace("", np.nan).astype(
        {"seconds": float, "completion_seconds": float})
    from reports.results import cost
    assert cost(df).tolist() == pytest.approx([6.0, 6.0])
