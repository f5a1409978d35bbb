"""The "Adding a method" example of docs/comparing.md, run as written from a folder outside
the repository."""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
PAGE = Path(__file__).resolve().parents[1] / "docs" / "comparing.md"


def example_blocks():
    """(files {relative path: text}, folder to run in, shell commands) from the page."""
    text = PAGE.read_text().split("## Adding a method", 1)[1].split("\n## ", 1)[0]
    files = dict(re.findall(r"<!-- file: (\S+) -->\n```\w*\n(.*?)```", text, re.S))
    folder, commands = re.search(r"<!-- run in: (\S+) -->\n```sh\n(.*?)```", text, re.S).groups()
    return files, folder, [c for c in commands.splitlines() if c.strip()]


def test_documented_example_runs_checks_and_compares(tmp_path):
    files, folder, commands = example_blocks()
    assert "mymethods/best_fit.py" in files and commands
    for rel, body in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(body)
    bindir = Path(sys.executable).parent
    env = dict(os.environ, PATH=f"{bindir}{os.pathsep}{os.environ['PATH']}")
    outs = []
    for cmd in commands:
        cmd = re.sub(r"\bpython\b", f'"{sys.executable}"', cmd, count=1)
        r = subprocess.run(cmd, shell=True, cwd=tmp_path / folder, env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, (cmd, r.stdout[-2000:], r.stderr[-2000:])
        outs.append(r.stdout)
    kit, _, compare = outs
    assert kit.count(": passed") == 7 and "failed" not in kit
    # on `lateral` paraperspective beats weak perspective, and so does the best fit
    row = next(line for line in compare.splitlines() if line.startswith("| lateral"))
    assert row.rstrip(" |").endswith("better"), compare
