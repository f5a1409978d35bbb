"""Fetching the recorded datasets: the registry, the mirror, atomic checked downloads.

A copy of the recorded data (found through the `data_root` fixture, copied into a temporary
folder; the tests that take it are marked `recorded`) is served at the registry URLs' paths by the standard library's http.server on
127.0.0.1, and BENCH_DATA_MIRROR points there; no test contacts any other host (in this
process a guard on socket.connect refuses it).
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from bench.types import ConfigError
from datasets.__main__ import main
from datasets.fetch import (MIRROR_ENV, citations, fetch, files, registry, source_url)

REPO = Path(__file__).resolve().parents[1]
HEX40, HEX64 = re.compile(r"^[0-9a-f]{40}$"), re.compile(r"^[0-9a-f]{64}$")
#: The last of the 36 Model House files in the registry's order: the 35 before it are fetched.
VICTIM = "model-house/house.p3d"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class Handler(SimpleHTTPRequestHandler):
    """Serves the folder; `faults` maps a URL path to 'corrupt' (one byte changed), 'truncate'
    (the full Content-Length, half the body) or 'gone' (404); a fault with a count of uses
    left goes away after them. Every request path is recorded in `requests`."""

    def __init__(self, *args, faults, requests, **kwargs):
        self.faults, self.requests = faults, requests
        super().__init__(*args, **kwargs)

    def do_GET(self):
        self.requests.append(self.path)
        fault = self.faults.get(self.path)
        if fault is None:
            return super().do_GET()
        kind, uses = fault
        if uses is not None:
            self.faults[self.path] = (kind, uses - 1) if uses > 1 else None
        if kind == "gone":
            return self.send_error(404)
        body = Path(self.translate_path(self.path)).read_bytes()
        self.send_response(200)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if kind == "corrupt":
            self.wfile.write(body[:100] + bytes([body[100] ^ 1]) + body[101:])
        else:
            self.wfile.write(body[:len(body) // 2])
        self.close_connection = True

    def log_message(self, *args):
        pass


class Server:
    def __init__(self, folder: Path):
        self.faults, self.requests = {}, []
        handler = partial(Handler, faults=self.faults, requests=self.requests,
                          directory=str(folder))
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def fault(self, path: str, kind: str, uses: int | None = None) -> None:
        entry = next(e for e in registry() if e.path == path)
        self.faults[urlsplit(entry.url).path] = (kind, uses)

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture(scope="module")
def served(data_root, tmp_path_factory):
    """A copy of the recorded data laid out at the registry URLs' paths, served on loopback."""
    folder = tmp_path_factory.mktemp("mirror")
    for entry in registry():
        target = folder / urlsplit(entry.url).path.lstrip("/")
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(Path(data_root) / entry.path, target)
    server = Server(folder)
    yield server
    server.close()


@pytest.fixture(autouse=True)
def loopback_only(monkeypatch):
    """No proxy, and no connection from this process to anything but 127.0.0.1."""
    for name in ("http_proxy", "https_proxy", "all_proxy", "HTTP_PROXY", "HTTPS_PROXY",
                 "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1")
    connect = socket.socket.connect

    def guarded(sock, address):
        if sock.family in (socket.AF_INET, socket.AF_INET6) and address[0] != "127.0.0.1":
            raise OSError(f"test tried to contact {address}")
        return connect(sock, address)

    monkeypatch.setattr(socket.socket, "connect", guarded)


@pytest.fixture
def mirror(served, monkeypatch):
    monkeypatch.setenv(MIRROR_ENV, served.url)
    served.faults.clear()
    return served


def check_nothing_invalid(root: Path) -> list[str]:
    """Every file under root is a registered file with its registered SHA-256 (no temporary
    file, nothing half-written); returns their paths."""
    known = {e.path: e.sha256 for e in registry()}
    found = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    for path in found:
        assert path in known, f"left behind: {path}"
        assert sha256(root / path) == known[path], f"{path} does not match its checksum"
    return found


# --------------------------------------------------------------------------- the registry
def test_registry_entries_are_pinned_and_cited():
    entries = registry()
    assert len(entries) == len({e.path for e in entries}) == 578
    for e in entries:
        parts = urlsplit(e.url)
        assert parts.scheme == "https" and parts.netloc == "raw.githubusercontent.com", e.url
        owner, repo, commit, *rest = parts.path.lstrip("/").split("/")
        assert HEX40.match(commit) and rest, f"{e.url} is not pinned to a commit"
        assert HEX64.match(e.sha256) and e.size > 0
        assert not e.path.startswith("/") and ".." not in e.path.split("/")
        assert set(e.datasets) <= set(citations()), e.datasets
    assert list(citations()) == ["house", "merton", "dino", "wadham", "corridor", "library",
                                 "merton2", "merton3", "hopkins", "cmu_house", "temple_ring",
                                 "dino_ring"]
    for name in citations():
        assert files([name]), f"{name} has no data file"
    assert [e.path for e in files(["merton3"])] == ["vgg-pba/Merton_3/merton_3.mat",
                                                    "vgg-pba/README.md"]
    assert {e.path for e in files(["house"], images=True)} - {e.path for e in files(["house"])} \
        == {f"model-house/images/house.00{i}.pgm" for i in range(10)}
    assert [e.path for e in files(["temple_ring"])] == [
        f"middlebury-temple-ring/{n}" for n in ("README.txt", "templeR_ang.txt", "templeR_par.txt")]
    assert len(files(["dino_ring"], images=True)) == 52  # 48 PNG views beside 4 text files


def test_registry_matches_the_recorded_data(data_root):
    """Sizes and checksums are those of the files under the data root, and the layout is
    the same (everything there but the provenance notes is registered)."""
    root = Path(data_root)
    for e in registry():
        path = root / e.path
        assert path.stat().st_size == e.size, e.path
        assert sha256(path) == e.sha256, e.path
    there = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()
             and p.name not in ("SOURCE.txt", "MANIFEST.tsv")}
    assert there == {e.path for e in registry()}


def test_mirror_replaces_scheme_and_host_only():
    entry = next(e for e in registry() if e.path == "rotdino/dino_Ps.mat")
    assert source_url(entry) == entry.url
    assert source_url(entry, "http://10.0.0.1:8080/data/") == (
        "http://10.0.0.1:8080/data/zinsmatt/SpaceCarving/"
        "7c279df72fc5bd00f04a68fe9b2bf28085b62c11/data/dino_Ps.mat")
    with pytest.raises(ConfigError, match=r"BENCH_DATA_MIRROR='/srv/data'; expected an http"):
        source_url(entry, "/srv/data")


# --------------------------------------------------------------------------- fetching
def test_fetch_all_gives_byte_identical_files(mirror, data_root, tmp_path):
    root = tmp_path / "cache"
    assert fetch(["all"], root) == (386, 0)  # images only when asked
    assert not any(e.image for e in registry() if (root / e.path).exists())
    assert fetch(["all"], root, images=True) == (192, 386)
    for e in registry():
        assert (root / e.path).read_bytes() == (Path(data_root) / e.path).read_bytes(), e.path
    assert len(check_nothing_invalid(root)) == 578
    asked = len(mirror.requests)
    assert fetch(["all"], root, images=True) == (0, 578)
    assert len(mirror.requests) == asked, "a valid file was downloaded again"


def test_an_invalid_file_in_place_is_replaced(mirror, tmp_path):
    target = tmp_path / "rotdino" / "rotdino.M_inliers.txt"
    target.parent.mkdir()
    target.write_bytes(b"0" * next(e.size for e in registry() if e.path == "rotdino/"
                                   "rotdino.M_inliers.txt"))
    assert fetch(["dino"], tmp_path) == (3, 0)
    assert check_nothing_invalid(tmp_path) == [e.path for e in files(["dino"])]


@pytest.mark.parametrize("fault", ["corrupt", "truncate", "gone", "down"])
def test_failed_download_is_one_line_and_leaves_nothing(mirror, tmp_path, capsys, monkeypatch,
                                                        fault):
    failing = "model-house/README-2D" if fault == "down" else VICTIM  # the first, or VICTIM
    entry = next(e for e in registry() if e.path == failing)
    if fault == "down":
        with socket.socket() as sock:  # a port nothing listens on
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
        monkeypatch.setenv(MIRROR_ENV, f"http://127.0.0.1:{port}")
    else:
        mirror.fault(VICTIM, fault)
    code = main(["fetch", "house", "--data-root", str(tmp_path), "--retries", "0"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    url = source_url(entry, os.environ[MIRROR_ENV])
    assert err.startswith(f"error: {failing}: ") and url in err
    if fault == "corrupt":
        assert f"does not match its SHA-256 {entry.sha256}" in err
    if fault == "gone":
        assert "(HTTP 404)" in err
    if fault == "down":
        assert f"place the file by hand at {tmp_path / failing}" in err
        assert f"sha256 {entry.sha256}" in err
    assert not (tmp_path / failing).exists()
    fetched = check_nothing_invalid(tmp_path)
    if fault == "down":
        assert fetched == []
        assert list(tmp_path.iterdir()) == [], "an empty folder was left behind"
    else:  # the files before the failed one are fetched and valid
        assert len(fetched) == 35 and all(p.startswith("model-house/") for p in fetched)


def test_a_failure_that_goes_away_is_retried(mirror, tmp_path):
    mirror.fault(VICTIM, "corrupt", uses=1)
    assert fetch(["house"], tmp_path, retries=1) == (37, 0)
    assert len(check_nothing_invalid(tmp_path)) == 37


def test_command_line_fetch_and_list(mirror, tmp_path, capsys):
    assert main(["fetch", "merton3", "library", "--data-root", str(tmp_path)]) == 0
    assert capsys.readouterr().out.strip() == (
        f"merton3, library: 3 files downloaded, 0 already there, in {tmp_path}")
    assert check_nothing_invalid(tmp_path) == ["vgg-pba/Library/library.mat",
                                               "vgg-pba/Merton_3/merton_3.mat",
                                               "vgg-pba/README.md"]
    assert main(["list", "--data-root", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"data root: {tmp_path}" and lines[1].split()[:5] == [
        "name", "files", "size", "images", "fetched"]
    rows = {line.split()[0]: line.split() for line in lines[2:]}
    assert list(rows) == list(citations())
    assert rows["merton3"][1:5] == ["2", "39", "kB", "-"] and rows["merton3"][5] == "yes"
    assert rows["house"][1:7] == ["37", "359", "kB", "4.4", "MB", "no"]
    assert rows["wadham"][5:7] == ["partly", "(1/2)"]
    assert lines[2].endswith(citations()["house"])
    assert main(["fetch", "--list", "--data-root", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines() == lines


@pytest.mark.parametrize("argv, words", [
    (["fetch", "nosuch"], "unknown dataset 'nosuch'; valid: house, merton, dino"),
    (["fetch"], "name the datasets to fetch; valid: house"),
    (["fetch", "house", "--retries", "x"], "--retries"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
])
def test_bad_command_line_is_one_line_exit_2(argv, words, capsys, tmp_path):
    try:
        code = main(argv + ["--data-root", str(tmp_path)])
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and words in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def empty_mirror(tmp_path, monkeypatch):
    """A mirror serving nothing (the test below needs no data, only to see that nothing is
    asked of it)."""
    (tmp_path / "served").mkdir()
    server = Server(tmp_path / "served")
    monkeypatch.setenv(MIRROR_ENV, server.url)
    yield server
    server.close()


@pytest.mark.slow
def test_bench_never_downloads_and_names_the_fetch_command(empty_mirror, tmp_path):
    """With no data root set and an empty cache, a recorded dataset exits 2 with one line
    naming the fetch command; the mirror is never asked for anything."""
    env = {k: v for k, v in os.environ.items() if k != "BENCH_DATA_ROOT"}
    env.update(XDG_CACHE_HOME=str(tmp_path / "cache"), PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "bench", "method=weak", "dataset=house",
                           "trials=1", f"out_root={tmp_path / 'out'}"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "`python -m datasets fetch house`" in lines[0]
    assert str(tmp_path / "cache" / "affine-bench" / "model-house") in lines[0]
    assert empty_mirror.requests == []
    assert not (tmp_path / "cache" / "affine-bench").exists()
