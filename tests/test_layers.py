"""The direction of imports (docs/architecture.md): the reports read results through the
kernel (bench/types.py, bench/kernel.py, bench/scoring.py) alone, and the kernel imports
nothing else of the project. Read from the source with ast, so that a lazy import inside a function counts."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bench", "methods", "datasets", "reports")
KERNEL = {"bench.types", "bench.kernel", "bench.scoring"}


def project_imports(path: Path) -> set[str]:
    """The modules of the project that `path` imports, anywhere in it."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # `from bench import kernel` imports bench.kernel; `from bench.types import X`,
            # bench.types
            names = [node.module] if "." in node.module else [
                f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n for n in names if n.split(".")[0] in PACKAGES}
    return found


def test_the_parser_sees_every_form_of_import(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("import numpy\nimport bench.records\nfrom datasets.hopkins import category\n"
                   "from reports import stats\nfrom . import x\n"
                   "def f():\n    from methods.weak import Weak\n")
    assert project_imports(src) == {"bench.records", "datasets.hopkins", "reports.stats",
                                    "methods.weak"}


REPORTS = sorted((ROOT / "reports").rglob("*.py"))


def test_the_reports_subpackages_are_seen():
    assert {p.parent.name for p in REPORTS} >= {"reports", "pages", "nightly", "leaderboard",
                                                 "map", "papers"}


@pytest.mark.parametrize("path", REPORTS, ids=lambda p: str(p.relative_to(ROOT / "reports")))
def test_reports_import_only_the_kernel_of_the_harness(path):
    outside = {n for n in project_imports(path) if not n.startswith("reports")}
    name = path.relative_to(ROOT)
    assert outside <= KERNEL, f"{name} imports {sorted(outside - KERNEL)}"


@pytest.mark.parametrize("name", sorted(KERNEL))
def test_the_kernel_imports_nothing_else_of_the_project(name):
    path = ROOT / (name.replace(".", "/") + ".py")
    assert project_imports(path) <= KERNEL - {name}
