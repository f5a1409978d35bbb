"""method=command (bench/command.py): an outside program per trial, exact on its model's
images, and every way it can go wrong a `failed` row while the run goes on; the C example
of docs/comparing.md built and run as documented."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench.command import Command
from bench.conformance import CHECKS, check_method, main as conformance_main, model_sequence
from bench.runner import run_trial
from bench.scoring import align_rms
from bench.types import ConfigError, InputError
from datasets.seqfile import load_sequence
from methods.orthographic import Orthographic
from needs import missing, need, toolchain_missing
from procs import is_running

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "tomasi_kanade_c"
PAGE = ROOT / "docs" / "comparing.md"
TEMPLATE = dict(method="command", dataset="orthographic", trial=0, seed=0)


@pytest.fixture(scope="module")
def tk(tmp_path_factory) -> str:
    """The C example built with its Makefile into a temporary folder: its path."""
    need(toolchain_missing())
    out = tmp_path_factory.mktemp("tk") / "tomasi_kanade"
    r = subprocess.run(["make", "-C", str(EXAMPLE), f"OUT={out}"], capture_output=True,
                       text=True)
    if r.returncode != 0:
        missing(f"the C example does not build (Debian: liblapacke-dev libzip-dev): "
                f"{r.stderr.strip().splitlines()[-1:]}")
    return str(out)


def exact(noise: float = 0.0):
    return model_sequence("orthographic", np.random.default_rng(3), noise)


def trial(command: str, sequence=None, timeout: float | None = None):
    record, _ = run_trial(Command(command, exact_model="orthographic"),
                          sequence or exact(), dict(TEMPLATE), "block", timeout=timeout)
    return record


# --------------------------------------------------------------------------- the C program
def test_c_program_is_exact_on_exact_orthographic_images(tk):
    record = trial(f"{tk} {{input}} {{output}}")
    assert record.status == "ok", record.error
    assert record.shape_rms_mirror < 1e-10 and record.fit_px < 1e-9
    assert record.seconds > 0


def test_c_program_matches_the_python_orthographic_method_on_noisy_images(tk):
    seq = exact(noise=0.5)
    c = Command(f"{tk} {{input}} {{output}}").reconstruct(seq)
    py = Orthographic().reconstruct(seq)
    # the same factorization in two languages: the model images agree to rounding, the
    # shapes up to the free rotation of the world frame
    assert np.abs(c.fitted - py.fitted).max() < 1e-9
    assert align_rms(py.points, c.points, mirror=False) < 1e-9
    assert np.abs(c.R @ c.R.transpose(0, 2, 1) - np.eye(3)).max() < 1e-12


def test_c_program_passes_the_conformance_kit(tk):
    results = check_method(Command(f"{tk} {{input}} {{output}}", exact_model="orthographic"))
    assert [s for _, s, _ in results] == ["passed"] * len(CHECKS), results


def test_the_conformance_command_takes_a_command_method_as_overrides(tk, capsys):
    code = conformance_main(["method=command", f'method.command="{tk} {{input}} {{output}}"',
                             "method.exact_model=orthographic"])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0 and len(lines) == len(CHECKS)
    assert all(ln.startswith("method=command method.command=") and ln.endswith(": passed")
               for ln in lines), lines


def test_c_program_refuses_missing_tracks_as_bad_input(tk):
    seq = exact()
    seq.tracks[2, 5] = np.nan
    record = trial(f"{tk} {{input}} {{output}}", seq)  # the runner's missing=block: complete
    assert record.status == "ok" and record.points == seq.points - 1
    with pytest.raises(InputError) as err:
        Command(f"{tk} {{input}} {{output}}").reconstruct(seq)
    assert str(err.value) == ("the program refused the input (exit status 2): tomasi_kanade: "
                              "tracks: frame 2 point 5 is missing (NaN); this program needs "
                              "complete, finite tracks")


# --------------------------------------------------------------------------- the input file
def test_the_input_file_holds_the_given_sequence_without_its_truth(tmp_path):
    saved = tmp_path / "saved.npz"
    seq = exact()
    record = trial(f"sh -c 'cp \"$0\" {saved}' {{input}} {{output}}", seq)
    assert record.status == "failed" and "wrote no {output} file" in record.error
    keys = sorted(np.load(saved).files)
    assert keys == ["K", "image_size", "name", "tracks"]
    again = load_sequence(saved)
    assert np.array_equal(again.tracks, seq.tracks) and np.array_equal(again.K, seq.K)
    assert seq.image_size is not None and again.image_size == seq.image_size


def test_placeholders_are_shell_quoted_then_the_line_is_split():
    a, b = "/tmp/a b/in.npz", "/tmp/o'ut.npz"
    assert Command("prog --x=1 {input} --out={output}").argv(a, b) == [
        "prog", "--x=1", a, "--out=" + b]
    assert Command('sh -c "cat {input} > {output}"').argv(a, "/tmp/out.npz") == [
        "sh", "-c", "cat '/tmp/a b/in.npz' > /tmp/out.npz"]


@pytest.mark.parametrize("command, words", [
    ("prog {input}", "holding {input} and {output}"),
    ("prog '{input} {output}", "does not split"),
])
def test_a_bad_command_line_is_a_failed_row_naming_it(command, words):
    record = trial(command)
    assert record.status == "failed" and record.error.startswith("ConfigError") \
        and words in record.error, record.error


def test_a_bad_declaration_is_refused():
    with pytest.raises(ConfigError, match="`camera` must be one of none, principal_point, "
                                          "intrinsics, got 'K'"):
        Command("true {input} {output}", camera="K").reconstruct(exact())
    with pytest.raises(ConfigError, match="`accepts_missing` must be true or false"):
        Command("true {input} {output}", accepts_missing="no").reconstruct(exact())


# --------------------------------------------------------------------------- failures
def test_a_failing_program_is_a_failed_row_with_its_last_stderr_line():
    script = "echo reading >&2; echo 'cannot factorize: no motion' >&2; echo; exit 3"
    record = trial(f'sh -c "{script}" {{input}} {{output}}')
    assert record.status == "failed"
    assert record.error == "ProgramError: exit status 3: cannot factorize: no motion"


def test_a_long_stderr_line_is_shortened():
    record = trial("sh -c \"printf '%0400d' 0 >&2; exit 1\" {input} {output}")
    assert record.error == "ProgramError: exit status 1: " + "0" * 300 + "..."


def test_a_program_killed_by_a_signal_is_a_failed_row():
    record = trial('sh -c "kill -SEGV $$" {input} {output}')
    assert record.error == "ProgramError: killed by signal 11: (nothing on stderr)"


def test_a_program_that_cannot_start_is_a_failed_row(tmp_path):
    record = trial(f"{tmp_path}/nothing-here {{input}} {{output}}")
    assert record.error == (f"ProgramError: cannot start '{tmp_path}/nothing-here': "
                            "No such file or directory")


def test_a_hanging_program_is_killed_with_its_children_at_the_timeout(tmp_path):
    pids = tmp_path / "pids"
    script = f"sleep 100 & echo $! > {pids}; echo $$ >> {pids}; wait"
    t0 = time.perf_counter()
    record = trial(f'sh -c "{script}" {{input}} {{output}}', timeout=1.0)
    elapsed = time.perf_counter() - t0
    assert record.status == "failed" and record.error == (
        "TrialTimeout: the program did not finish within 1 s; it was killed with its "
        "process group")
    assert 1.0 <= elapsed < 10.0
    started = [int(p) for p in pids.read_text().split()]
    assert len(started) == 2
    deadline = time.monotonic() + 5.0  # the orphaned sleep is reaped by init
    while any(is_running(p) for p in started) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(is_running(p) for p in started)


def test_processes_a_program_leaves_behind_are_killed_when_it_exits(tmp_path, tk):
    pids = tmp_path / "pids"
    record = trial(f'sh -c "sleep 100 & echo $! > {pids}; exec {tk} \\"$0\\" \\"$1\\"" '
                   "{input} {output}")
    assert record.status == "ok", record.error
    left = int(pids.read_text())
    deadline = time.monotonic() + 5.0
    while is_running(left) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not is_running(left)


N, M = 20, 8  # the exact sequence's points and frames


@pytest.mark.parametrize("arrays, message", [
    ({"points3d": np.zeros((N - 1, 3))}, "points3d: expected shape (20, 3), found (19, 3)"),
    ({"points3d": np.full((N, 3), "x")},
     "points3d: expected a numeric (float or integer) array, found dtype <U1"),
    ({"points3d": np.zeros((N, 3), complex)},
     "points3d: expected a numeric (float or integer) array, found dtype complex128"),
    ({"points3d": np.where(np.arange(3 * N).reshape(N, 3) == 7, np.inf, 0.0)},
     "points3d: contains inf at index (2, 1); values must be finite"),
    ({"points3d": np.zeros((N, 3)), "R": np.zeros((M, 3))},
     "R: expected shape (8, 3, 3), found (8, 3)"),
    ({"points3d": np.zeros((N, 3)), "images": np.zeros((M, N))},
     "images: expected shape (8, 20, 2), found (8, 20)"),
    ({"R": np.zeros((M, 3, 3))}, "no `points3d` (found keys: R)"),
    ({"points3d": np.zeros((N, 3)), "fitted": np.zeros((M, N, 2))},
     "unknown key 'fitted'; valid keys: points3d, R, t, images"),
    (None, "not a readable .npz archive (a zip of .npy arrays): damaged, truncated or "
           "another format"),
])
def test_bad_output_is_a_failed_row_naming_what_is_wrong(tmp_path, arrays, message):
    made = tmp_path / "made.npz"
    if arrays is None:
        made.write_text("points3d = 1 2 3\n")
    else:
        np.savez(made, **arrays)
    record = trial(f"sh -c 'cp {made} \"$1\"' {{input}} {{output}}")
    assert record.status == "failed"
    assert record.error == f"ProgramError: its output result.npz: {message}"


def test_a_program_writing_nothing_is_a_failed_row():
    record = trial("true {input} {output}")
    assert record.error == "ProgramError: exited 0 but wrote no {output} file"


# --------------------------------------------------------------------------- whole runs
@pytest.mark.slow
def test_a_run_goes_on_past_failing_hanging_and_bad_programs_and_exits_0(tmp_path, tk):
    """Trials 0-4: ok, failing, hanging, bad output, ok; the run exits 0 with them all."""
    bad = tmp_path / "bad.npz"
    np.savez(bad, points3d=np.zeros((3, 3)))
    pids = tmp_path / "pids"
    (tmp_path / "program.sh").write_text(f"""
n=$(cat {tmp_path}/count 2>/dev/null || echo 0); echo $((n + 1)) > {tmp_path}/count
case $n in
  1) echo 'no motion: refused' >&2; exit 1 ;;
  2) sleep 100 & echo $! > {pids}; wait ;;
  3) cp {bad} "$2" ;;
  *) exec {tk} "$1" "$2" ;;
esac
""")
    command = f"sh {tmp_path}/program.sh {{input}} {{output}}"
    r = subprocess.run([sys.executable, "-m", "bench", "method=command",
                        f"method.command='{command}'", "dataset=lateral", "trials=5",
                        "timeout=1", f"hydra.run.dir={tmp_path}/run", "progress=false"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = pd.read_csv(tmp_path / "run" / "results.csv").sort_values("trial")
    assert rows["status"].tolist() == ["ok", "failed", "failed", "failed", "ok"]
    errors = rows["error"].tolist()
    assert errors[1] == "ProgramError: exit status 1: no motion: refused"
    assert errors[2].startswith("TrialTimeout: the program did not finish within 1 s")
    assert errors[3] == ("ProgramError: its output result.npz: points3d: expected shape "
                         "(50, 3), found (3, 3)")
    assert not is_running(int(pids.read_text()))
    ok = rows[rows["status"] == "ok"]
    assert (ok["seconds"] > 0).all() and (ok["shape_rms_mirror"] < 1).all()


def documented_commands() -> list[str]:
    """The commands of comparing.md's C example, as a user types them."""
    text = PAGE.read_text().split("## A method in another language", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"<!-- run in: repository root -->\n```sh\n(.*?)```", text, re.S).group(1)
    return [c for c in block.splitlines() if c.strip()]


@pytest.mark.slow
def test_the_documented_c_example_builds_checks_and_compares(tmp_path, tk):
    """comparing.md's commands, run in a copy of the example's folder (the build in place)."""
    shutil.copytree(EXAMPLE, tmp_path / "examples" / "tomasi_kanade_c",
                    ignore=shutil.ignore_patterns("tomasi_kanade"))
    outs = []
    for cmd in documented_commands():
        cmd = re.sub(r"^python\b", f'"{sys.executable}"', cmd)
        r = subprocess.run(cmd, shell=True, cwd=tmp_path, capture_output=True, text=True,
                           timeout=600)
        assert r.returncode == 0, (cmd, r.stdout[-2000:], r.stderr[-2000:])
        outs.append(r.stdout)
    kit, compare = outs[1], outs[-1]
    assert kit.count(": passed") == len(CHECKS) and "failed" not in kit
    row = next(line for line in compare.splitlines() if line.startswith("| lateral"))
    assert row.rstrip(" |").endswith("equivalent"), compare
    rows = pd.read_csv(next(tmp_path.glob("outputs/*/results.csv")))
    c, py = (rows[rows["method"] == m].set_index("trial")["shape_rms_mirror"]
             for m in ("tomasi_kanade_c", "orthographic"))
    assert len(c) == len(py) > 1 and np.allclose(c, py, rtol=1e-9, atol=0)
