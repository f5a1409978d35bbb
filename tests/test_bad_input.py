"""Bad input everywhere input enters, through the real command line.

The corpus: malformed .npz and CSV sequence files, recorded files with bad indices, bad
configuration. The cases in CLI run `python -m bench ...` in a subprocess (a few at a
time, once per module) and must give exit status 2, exactly one line on stderr that says
where (the file, and the line for text) and what is wrong, no traceback, and no run
folder or results under `out_root`; the other cases, variants of the same damage, go
through the same loaders in this process and must raise a one-line error of exit status 2
that says the same. Untrusted files: loading never unpickles, and saved reconstructions
stay inside the run folder.
"""
from __future__ import annotations

import io
import pickle
import shutil
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from datasets.fetch import data_root as resolve_root
from needs import data_missing, need

M, N = 5, 8
REAL_DATA = resolve_root()  # BENCH_DATA_ROOT, else the per-user cache (as conftest.py)


def arrays(**changes) -> dict:
    """A valid sequence's arrays (M frames, N points), with `changes` applied (None drops)."""
    rng = np.random.default_rng(1)
    out = {"tracks": rng.uniform(50, 550, (M, N, 2)),
           "K": np.array([[600.0, 0, 300], [0, 600, 300], [0, 0, 1]]),
           "points3d": rng.standard_normal((N, 3)),
           "R": np.broadcast_to(np.eye(3), (M, 3, 3)).copy(),
           "t": np.tile([0.0, 0, 10], (M, 1))}
    out.update(changes)
    return {k: v for k, v in out.items() if v is not None}


def npz_bytes(**changes) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays(**changes))
    return buf.getvalue()


def with_value(key, index, value, **changes) -> dict:
    a = arrays(**changes)[key].copy()
    a[index] = value
    return {key: a}


def npy_header_member(shape: tuple, dtype: str = "<f8", payload: bytes = b"\0" * 64) -> bytes:
    """A zip with a `tracks.npy` whose header declares `shape` but holds only `payload`."""
    head = np.lib.format.header_data_from_array_1_0(np.zeros(1))
    head.update(shape=shape, descr=dtype)
    npy = io.BytesIO()
    np.lib.format.write_array_header_1_0(npy, head)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("tracks.npy", npy.getvalue() + payload)
    return buf.getvalue()


class Marker:
    """Unpickling this would create the file `path`: code execution from a data file."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (Path.touch, (Path(self.path),))


def write_pickle_member(path: Path, marker: Path) -> tuple:
    """An .npz whose `tracks` member is an object array holding a Marker."""
    obj = np.empty(1, dtype=object)
    obj[0] = Marker(marker)
    np.savez(path, tracks=obj)
    return ()


TRACKS_OK = "frame,point,x,y\n" + "".join(
    f"{m},{n},{100 + 10 * n + m},{200 + 7 * n - m}\n" for m in range(M) for n in range(N))


def csv_rows(*rows: str, header: str = "frame,point,x,y") -> str:
    """TRACKS_OK with its header replaced and `rows` appended."""
    body = TRACKS_OK.split("\n", 1)[1]
    return (header + "\n" if header else "") + body + "".join(r + "\n" for r in rows)


# --------------------------------------------------------------------------- the corpus
@dataclass
class Case:
    """Files to write (name -> bytes or str) and the command line; `where`: what the
    error line must contain (the file's name, its line)."""

    files: dict = field(default_factory=dict)
    args: tuple = ()
    where: tuple = ()
    setup: Callable | None = None  # setup(tmp) -> extra args, for recorded folders


def npz(data, *where) -> Case:
    return Case({"bad.npz": data}, ("dataset=file", "dataset.path=bad.npz"),
                ("bad.npz",) + where)


def csvcase(text, *where, extra: dict | None = None) -> Case:
    files = {"seq/tracks.csv": text, **(extra or {})}
    return Case(files, ("dataset=file", "dataset.path=seq"), where)


def config(*args, where=()) -> Case:
    return Case({}, args, where)


GOOD = npz_bytes()

CASES = {
    # --- NPZ
    "npz-truncated-half": npz(GOOD[: len(GOOD) // 2]),
    "npz-empty-file": npz(b""),
    "npz-not-a-zip": npz(b"frame,point,x,y\n0,0,1,2\n"),
    "npz-object-array": npz(npz_bytes(tracks=np.array([[1, "a"]], dtype=object)), "tracks"),
    "npz-pickle-file": npz(pickle.dumps({"tracks": np.zeros((M, N, 2))})),
    "npz-pickle-member": Case({}, ("dataset=file", "dataset.path=bad.npz"), ("bad.npz",),
                              setup=lambda tmp: write_pickle_member(tmp / "bad.npz",
                                                                    tmp / "MARKER")),
    "npz-strings": npz(npz_bytes(tracks=np.full((M, N, 2), "1.0")), "tracks"),
    "npz-complex": npz(npz_bytes(tracks=np.ones((M, N, 2), complex)), "tracks"),
    "npz-structured": npz(npz_bytes(K=np.zeros(3, dtype=[("a", "f8"), ("b", "i4")])), "K"),
    "npz-tracks-3-coords": npz(npz_bytes(tracks=np.ones((M, N, 3))), "tracks",
                                "found (5, 8, 3)"),
    "npz-K-2x2": npz(npz_bytes(K=np.eye(2)), "K"),
    "npz-K-nan": npz(npz_bytes(**with_value("K", (0, 2), np.nan)), "K", "NaN"),
    "npz-K-negative-f": npz(npz_bytes(**with_value("K", (0, 0), -600.0)), "K"),
    "npz-points3d-nan": npz(npz_bytes(**with_value("points3d", (2, 1), np.nan)), "points3d"),
    "npz-points3d-wrong-N": npz(npz_bytes(points3d=np.zeros((N + 1, 3))), "points3d"),
    "npz-tracks-inf": npz(npz_bytes(**with_value("tracks", (1, 2, 0), np.inf)), "tracks",
                          "inf"),
    "npz-half-nan-point": npz(npz_bytes(**with_value("tracks", (1, 2, 0), np.nan)), "tracks"),
    # nothing observed: refused at load, naming the frame
    "npz-all-nan": npz(npz_bytes(tracks=np.full((M, N, 2), np.nan)), "tracks", "frame 0",
                       "no observed point"),
    "npz-frame-nan": npz(npz_bytes(**with_value("tracks", 3, np.nan)), "frame 3",
                         "no observed point"),
    "npz-over-max-file-bytes": Case({"big.npz": GOOD}, ("dataset=file", "dataset.path=big.npz",
                                                        "max_file_bytes=1K"),
                                    ("big.npz", "limit", "max_file_bytes=1024")),
    "npz-zero-frames": npz(npz_bytes(tracks=np.zeros((0, N, 2)), R=None, t=None), "tracks"),
    "npz-zero-points": npz(npz_bytes(tracks=np.zeros((M, 0, 2)), points3d=None), "tracks"),
    "npz-two-frames": npz(npz_bytes(tracks=np.ones((2, N, 2)), R=None, t=None), "frames"),
    "npz-three-points": npz(npz_bytes(tracks=np.ones((M, 3, 2)), points3d=None), "points"),
    "npz-absurd-shape": npz(npy_header_member((10**9, 10**9, 2)), "tracks"),
    "npz-absurd-negative-shape": npz(npy_header_member((-1, 8, 2)), "tracks"),
    "npz-short-data": npz(npy_header_member((M, N, 2)), "tracks", "truncated"),
    "npz-no-tracks": npz(npz_bytes(tracks=None), "tracks"),
    "npz-unknown-key": npz(npz_bytes(colour=np.zeros(3)), "colour"),
    "npz-R-not-rotation": npz(npz_bytes(R=np.ones((M, 3, 3))), "R"),
    "npz-R-without-t": npz(npz_bytes(t=None), "R"),
    "npz-name-not-text": npz(npz_bytes(name=np.arange(3)), "name"),
    "npz-missing-file": Case({}, ("dataset=file", "dataset.path=nothing.npz"),
                             ("nothing.npz",)),
    "npz-folder-without-tracks": Case({"empty/readme.txt": "x"},
                                      ("dataset=file", "dataset.path=empty"),
                                      ("tracks.csv",)),
    # --- CSV
    "csv-missing-header": csvcase(csv_rows(header=""), "tracks.csv:1", "header"),
    "csv-wrong-header": csvcase(csv_rows(header="frame,point,u,v"), "tracks.csv:1", "header"),
    "csv-duplicate-row": csvcase(csv_rows("2,3,1.0,2.0"), f"tracks.csv:{M * N + 2}",
                                 "duplicate"),
    "csv-non-numeric-x": csvcase(csv_rows("0,8,abc,2.0"), f"tracks.csv:{M * N + 2}", "x"),
    "csv-non-numeric-id": csvcase(csv_rows("one,8,1.0,2.0"), f"tracks.csv:{M * N + 2}",
                                  "frame"),
    "csv-negative-frame": csvcase(csv_rows("-1,0,1.0,2.0"), f"tracks.csv:{M * N + 2}",
                                  "frame"),
    "csv-negative-point": csvcase(csv_rows("0,-4,1.0,2.0"), f"tracks.csv:{M * N + 2}",
                                  "point"),
    "csv-absurd-id": csvcase(csv_rows("0,999999999999,1.0,2.0"), f"tracks.csv:{M * N + 2}",
                             "point"),
    "csv-absurd-size": csvcase(csv_rows("20000,20000,1.0,2.0"), "tracks.csv"),
    "csv-inf-value": csvcase(csv_rows("0,8,inf,2.0"), f"tracks.csv:{M * N + 2}", "x"),
    "csv-too-few-fields": csvcase(csv_rows("0,8,1.0"), f"tracks.csv:{M * N + 2}"),
    "csv-empty-file": csvcase("", "tracks.csv"),
    "csv-header-only": csvcase("frame,point,x,y\n", "tracks.csv"),
    "csv-not-utf8": csvcase(TRACKS_OK.encode() + b"0,8,\xff\xfe,1\n", "tracks.csv"),
    "csv-empty-frame": csvcase("frame,point,x,y\n" + "".join(
        f"{m},{n},1.0,{n}\n" for m in (0, 1, 3) for n in range(N)), "tracks.csv",
        "frame 2 has no observed point"),
    "csv-two-frames": csvcase("frame,point,x,y\n" + "".join(
        f"{m},{n},1.0,2.0\n" for m in range(2) for n in range(N)), "tracks.csv", "frames"),
    "csv-points3d-duplicate": csvcase(
        TRACKS_OK, "points3d.csv:3", extra={"seq/points3d.csv": "point,X,Y,Z\n" + "".join(
            f"{n},0,0,{n}\n" for n in [0, 0] + list(range(1, N)))}),
    "csv-points3d-bad-header": csvcase(
        TRACKS_OK, "points3d.csv:1", extra={"seq/points3d.csv": "id,X,Y,Z\n0,0,0,0\n"}),
    "csv-camera-bad-json": csvcase(TRACKS_OK, "camera.json",
                                   extra={"seq/camera.json": '{"K": [[600, 0, 300],'}),
    "csv-camera-K-shape": csvcase(TRACKS_OK, "camera.json", "K",
                                  extra={"seq/camera.json": '{"K": [[600, 0], [0, 600]]}'}),
    "csv-camera-unknown-key": csvcase(TRACKS_OK, "camera.json", "focal",
                                      extra={"seq/camera.json": '{"focal": 600}'}),
    "csv-camera-huge-integer": csvcase(
        TRACKS_OK, "camera.json", extra={"seq/camera.json": '{"K": %d}' % 10**400}),
    # --- configuration
    "config-unknown-key": config("foo=1", where=("foo",)),
    "config-unknown-method-key": config("method=weak", "method.nope=1", where=("nope",)),
    "config-trials-text": config("trials=abc", where=("trials",)),
    "config-trials-zero": config("trials=0", where=("trials",)),
    "config-only-trials-beyond": config("only_trials=[0,2]", where=("only_trials", "0 to 1")),
    "config-seed-text": config("seed=abc", where=("seed",)),
    "config-frames-negative": config("dataset.frames=-3", where=("frames",)),
    "config-missing-choice": config("missing=sometimes", where=("missing", "block")),
    "config-timeout-text": config("timeout=abc", where=("timeout",)),
    "config-unknown-method": config("method=nosuch", where=("nosuch", "weak")),
    "config-unknown-dataset": config("dataset=nosuch", where=("nosuch", "approach")),
    "config-file-without-path": config("dataset=file", where=("path",)),
    "config-grid-motion": config("dataset=grid", "dataset.motion=spiral",
                                 where=("motion", "approach, lateral, orbit")),
    "config-map-grid": config("suite=map", "suite.grid=big", where=("big", "small")),
}


# --------------------------------------------------------------------------- recorded
def recorded_copy(tmp: Path, folder: str, dataset: str, damage: Callable[[Path], None]
                  ) -> tuple:
    """A copy of the text files of a recorded folder in tmp/data, damaged by damage(copy)."""
    src, dst = REAL_DATA / folder, tmp / "data" / folder
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("images", "*.jpg", "*.wrl"))
    damage(dst)
    return (f"dataset={dataset}", f"data_root={tmp / 'data'}")


def replace_line(path: Path, index: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[index] = text
    path.write_text("\n".join(lines) + "\n")


def drop_line(path: Path, index: int) -> None:
    lines = path.read_text().splitlines()
    del lines[index]
    path.write_text("\n".join(lines) + "\n")


def recorded(damage, *where, folder="model-house", dataset="house") -> Case:
    return Case({}, (), where, setup=lambda tmp: recorded_copy(tmp, folder, dataset, damage))


ROW = " ".join(["*"] * 9)
RECORDED = {
    "vgg-nview-index-beyond-corners": recorded(
        lambda d: replace_line(d / "house.nview-corners", 0, "999999 " + ROW),
        "house.nview-corners:1", "999999"),
    "vgg-nview-negative-index": recorded(
        lambda d: replace_line(d / "house.nview-corners", 1, "-5 " + ROW),
        "house.nview-corners:2", "-5"),
    "vgg-nview-text": recorded(
        lambda d: replace_line(d / "house.nview-corners", 2, "a " + ROW),
        "house.nview-corners:3"),
    "vgg-nview-short-line": recorded(
        lambda d: replace_line(d / "house.nview-corners", 3, "1 2"),
        "house.nview-corners:4"),
    "vgg-nview-binary": recorded(
        lambda d: (d / "house.nview-corners").write_bytes(b"\x00\xff\xfe garbage"),
        "house.nview-corners"),
    "vgg-P-short": recorded(lambda d: (d / "house.001.P").write_text("1 0 0 0\n0 1 0 0\n"),
                            "house.001.P"),
    "vgg-P-text": recorded(
        lambda d: replace_line(d / "house.000.P", 0, "one 0 0 0"), "house.000.P:1"),
    "vgg-P-singular": recorded(
        lambda d: (d / "house.002.P").write_text("0 0 0 1\n0 0 0 1\n0 0 0 1\n"),
        "house.002.P"),
    "vgg-P-missing": recorded(lambda d: (d / "house.003.P").unlink(), "house.003.P"),
    "vgg-corners-nan": recorded(
        lambda d: replace_line(d / "house.000.corners", 0, "nan 1.0"), "house.000.corners:1"),
    "vgg-p3d-text": recorded(
        lambda d: replace_line(d / "house.p3d", 0, "x y z"), "house.p3d:1"),
    "vgg-p3d-row-missing": recorded(lambda d: drop_line(d / "house.p3d", 10), "house.p3d"),
    "merton-nview-index-beyond-corners": recorded(
        lambda d: replace_line(d / "2D" / "nview-corners", 4, "5000 * *"),
        "nview-corners:5", "5000", folder="merton-college-1", dataset="merton"),
    "dino-odd-rows": recorded(lambda d: drop_line(d / "rotdino.M_inliers.txt", 0),
                              "rotdino.M_inliers.txt", folder="rotdino", dataset="dino"),
    "dino-text": recorded(
        lambda d: replace_line(d / "rotdino.M_inliers.txt", 3, "x"),
        "rotdino.M_inliers.txt:4", folder="rotdino", dataset="dino"),
}


# --------------------------------------------------------------------------- running
#: The cases run through the command line (every configuration case, and at least one of
#: each kind of file damage); the others run through the same loaders in this process.
CLI = {
    "npz-truncated-half", "npz-empty-file", "npz-object-array", "npz-pickle-file",
    "npz-pickle-member", "npz-complex", "npz-tracks-3-coords", "npz-points3d-nan",
    "npz-tracks-inf", "npz-zero-frames", "npz-absurd-shape", "npz-no-tracks",
    "npz-missing-file", "npz-all-nan", "npz-frame-nan", "npz-over-max-file-bytes",
    "csv-empty-frame",
    "csv-missing-header", "csv-duplicate-row", "csv-non-numeric-x", "csv-negative-frame",
    "csv-absurd-id", "csv-not-utf8", "csv-camera-bad-json", "csv-camera-huge-integer",
    "vgg-nview-index-beyond-corners", "vgg-P-short", "merton-nview-index-beyond-corners",
    "dino-text",
} | {name for name in CASES if name.startswith("config-")}
ALL = {**CASES, **RECORDED}


def prepare(name: str, case: Case, root: Path) -> tuple[Path, tuple]:
    """The case's folder with its files written, and its command-line arguments."""
    tmp = root / name
    tmp.mkdir()
    for rel, data in case.files.items():
        path = tmp / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, str):
            path.write_text(data)
        else:
            path.write_bytes(data)
    extra = tuple(case.setup(tmp) or ()) if case.setup else ()
    return tmp, case.args + extra


def run_case(name: str, case: Case, root: Path) -> tuple:
    tmp, args = prepare(name, case, root)
    out = tmp / "out"
    cmd = [sys.executable, "-m", "bench", "method=weak", "trials=2", "progress=false",
           f"out_root={out}", *args]
    proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=120)
    return proc, tmp, out


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    """Every command-line case's (process, folder, out_root), run a few at a time."""
    root = tmp_path_factory.mktemp("bad")
    names = [n for n in CLI if n in CASES or data_missing() is None]
    with ThreadPoolExecutor(3) as pool:
        futures = {n: pool.submit(run_case, n, ALL[n], root) for n in names}
    return {n: f.result() for n, f in futures.items()}


def params(names):
    out = []
    for name in sorted(names, key=list(ALL).index):
        marks = [pytest.mark.recorded] if name in RECORDED else []
        out.append(pytest.param(name, marks=marks, id=name))
    return out


def test_corpus_is_large_enough():
    assert len(ALL) >= 30 and len(CLI) >= 30
    assert CLI <= ALL.keys()


def check_line(line: str, case: Case) -> None:
    for text in case.where:
        assert text in line, f"{text!r} not in {line!r}"


@pytest.mark.parametrize("name", params(CLI))
@pytest.mark.slow
def test_bad_input_exits_2_with_one_line(outcomes, name):
    if name not in outcomes:
        need(data_missing())
    proc, tmp, out = outcomes[name]
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, f"exit {proc.returncode}; stderr: {proc.stderr[-2000:]}"
    assert "Traceback" not in proc.stderr + proc.stdout
    assert len(lines) == 1, f"stderr has {len(lines)} lines: {proc.stderr[-2000:]}"
    assert lines[0].startswith("error: ")
    check_line(lines[0], ALL[name])
    written = [p for p in out.rglob("*") if p.is_file()] if out.exists() else []
    assert written == [], f"left behind: {written}"
    runs = [p for p in out.rglob("*") if p.parent.name in ("runs", "sweeps")] \
        if out.exists() else []
    assert runs == [], f"run folders left behind: {runs}"
    assert not (tmp / "MARKER").exists()


@pytest.mark.parametrize("name", params(ALL.keys() - CLI))
def test_bad_file_is_an_input_error_naming_it(tmp_path, name):
    """The same loaders the command line uses, in this process: a harness error of exit
    status 2 with one line saying where and what."""
    from bench.types import HarnessError
    from datasets.recorded import Dino, House, Merton
    from datasets.seqfile import FileDataset

    if name in RECORDED:
        need(data_missing())
    tmp, args = prepare(name, ALL[name], tmp_path)
    opts = dict(a.split("=", 1) for a in args)
    if opts["dataset"] == "file":
        dataset = FileDataset(str(tmp / opts["dataset.path"]))
    else:
        kind = {"house": House, "merton": Merton, "dino": Dino}[opts["dataset"]]
        dataset = kind(root=opts["data_root"])
    with pytest.raises(HarnessError) as info:
        dataset.sequence(np.random.default_rng(0))
    assert info.value.exit_code == 2
    line = str(info.value)
    assert "\n" not in line
    check_line(line, ALL[name])


# --------------------------------------------------------------------------- untrusted files
def test_loading_never_unpickles(tmp_path):
    """An .npz member holding a pickled object whose unpickling would create a file."""
    from bench.types import InputError
    from datasets.seqfile import load_sequence

    marker = tmp_path / "MARKER"
    write_pickle_member(tmp_path / "evil.npz", marker)
    (tmp_path / "evil2.npz").write_bytes(pickle.dumps(Marker(marker)))
    for name in ("evil.npz", "evil2.npz"):
        with pytest.raises(InputError, match=name):
            load_sequence(tmp_path / name)
    assert not marker.exists()


def good_sequence_file(path: Path) -> None:
    from datasets.seqfile import save_sequence
    from datasets.synthetic import Approach

    path.parent.mkdir(parents=True, exist_ok=True)
    save_sequence(Approach(frames=4, points=6).sequence(np.random.default_rng(0)), path)


@pytest.mark.slow
def test_saved_reconstructions_stay_inside_the_run_folder(tmp_path):
    work = tmp_path / "a" / "b" / "c" / "d"
    good_sequence_file(work / "sub" / "seq.npz")
    good_sequence_file(tmp_path / "a" / "evil.npz")
    (work / "x").mkdir()
    run = tmp_path / "out" / "run"
    # a folder that a resumed run folder might hold, named like the label's first part
    (run / "reconstructions" / "file[path=x").mkdir(parents=True)
    before = {p for p in tmp_path.rglob("*") if run not in p.parents}
    for path in ("sub/seq.npz", "../../../b/c/d/sub/seq.npz", "x/../../../../evil.npz"):
        proc = subprocess.run(
            [sys.executable, "-m", "bench", "method=weak", "dataset=file",
             f"dataset.path={path}", "save=true", "progress=false", "resume=true",
             f"hydra.run.dir={run}"], cwd=work, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "Traceback" not in proc.stderr
    after = {p for p in tmp_path.rglob("*") if run not in p.parents}
    assert after == before, f"written outside the run folder: {after - before}"
    saved = list((run / "reconstructions").rglob("*.npz"))
    assert len(saved) == 3
    assert all(p.parent == run / "reconstructions" for p in saved)
