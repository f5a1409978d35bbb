"""The start-up check that `datasets` (also a PyPI name) and friends are this project's."""
import subprocess
import sys
import types

import pytest

from bench.checks import check_own_packages


def test_own_packages_pass():
    check_own_packages()  # raises SystemExit when one is not ours


def test_a_shadowing_package_is_named_with_exit_2(monkeypatch, capsys):
    fake = types.ModuleType("datasets")
    fake.__file__ = "/site-packages/datasets/__init__.py"
    monkeypatch.setitem(sys.modules, "datasets", fake)
    with pytest.raises(SystemExit) as exc:
        check_own_packages()
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "'datasets'" in err and "/site-packages/datasets/__init__.py" in err
    assert "shadows it" in err and err.count("\n") == 1


def test_command_line_refuses_a_shadowing_datasets_package(tmp_path):
    (tmp_path / "datasets").mkdir()
    (tmp_path / "datasets" / "__init__.py").write_text("# someone else's datasets\n")
    r = subprocess.run([sys.executable, "-m", "bench"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2
    assert "is not this harness's" in r.stderr and len(r.stderr.strip().splitlines()) == 1
