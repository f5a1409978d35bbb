"""tests/needs.py: what is missing skips, under CI=true fails; the data root is judged against
the whole registry; CI sets CI=true itself; a test that takes the data is marked `recorded`."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from datasets.fetch import registry
from needs import data_missing, need

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("ci, outcome", [("true", pytest.fail.Exception),
                                         ("1", pytest.skip.Exception),
                                         (None, pytest.skip.Exception)])
def test_a_missing_need_fails_only_under_ci_true(monkeypatch, ci, outcome):
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    with pytest.raises(outcome, match="no such thing here"):
        need("no such thing here")
    need(None)  # nothing missing: no outcome at all


def linked_root(tmp_path: Path, data_root: str, leave_out: str) -> Path:
    """A data root of symbolic links to every registered file but `leave_out`."""
    for entry in registry():
        if entry.path != leave_out:
            (tmp_path / entry.path).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / entry.path).symlink_to(Path(data_root) / entry.path)
    return tmp_path


def test_the_data_root_is_judged_on_every_registered_file(data_root, tmp_path):
    assert data_missing(data_root) is None
    last = registry()[-1].path  # whatever the registry lists last, image or not
    root = linked_root(tmp_path / "one-gone", data_root, last)
    reason = data_missing(str(root))
    assert reason.startswith(f"1 of the {len(registry())} registered files are missing or "
                             f"invalid under the data root {root} (the first: {last})"), reason


def test_a_file_that_differs_from_its_checksum_is_missing(data_root, tmp_path):
    entry = next(e for e in registry() if not e.image)
    root = linked_root(tmp_path, data_root, entry.path)
    data = bytearray((Path(data_root) / entry.path).read_bytes())
    data[0] ^= 1  # the same size, one bit changed
    (root / entry.path).write_bytes(bytes(data))
    assert f"(the first: {entry.path})" in data_missing(str(root))


def test_ci_sets_ci_true_before_the_tests():
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert "export CI=true" in lines
    assert lines.index("export CI=true") < lines.index(".venv/bin/python -m pytest")


def test_tests_that_take_the_data_are_marked_recorded():
    """`-m "not recorded"` leaves out the fetch tests that serve a copy of the data (through
    the `data_root` fixture, unmarked in their file), and keeps those that need none."""
    r = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m",
                        "not recorded", "tests/test_fetch.py"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    kept = {line.split("::")[1].split("[")[0] for line in r.stdout.splitlines() if "::" in line}
    assert kept == {"test_registry_entries_are_pinned_and_cited",
                    "test_mirror_replaces_scheme_and_host_only",
                    "test_bad_command_line_is_one_line_exit_2",
                    "test_bench_never_downloads_and_names_the_fetch_command"}, r.stdout
