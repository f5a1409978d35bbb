"""python -m reports publish: one static site of the nightly, the recorded suite and the
small map, every link of every page relative and resolving from file://."""
from __future__ import annotations

import json
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

REPORTS = [sys.executable, "-m", "reports"]


class Links(HTMLParser):
    """The href and src values of a page, and the ids it defines."""

    def __init__(self):
        super().__init__()
        self.links, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name in ("href", "src") and value is not None:
                self.links.append(value)
            if name == "id":
                self.ids.add(value)


def parsed(page: Path) -> Links:
    links = Links()
    links.feed(page.read_text(encoding="utf-8"))
    return links


def broken_links(site: Path) -> tuple[list[str], set[Path]]:
    """(every link that does not resolve, every page reached) walking from index.html as
    a browser on file:// would: a relative path from the page's folder, then its #id."""
    broken, seen, todo = [], set(), [site / "index.html"]
    while todo:
        page = todo.pop()
        if page in seen:
            continue
        seen.add(page)
        for link in parsed(page).links:
            parts = urlsplit(link)
            if parts.scheme in ("data", "http", "https", "mailto"):
                continue
            if parts.scheme or parts.netloc or link.startswith("/"):
                broken.append(f"{page.relative_to(site)}: {link} is not relative")
                continue
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if not target.is_file() or site.resolve() not in target.parents:
                broken.append(f"{page.relative_to(site)}: {link} (no such file in the site)")
                continue
            if target.suffix == ".html":
                if parts.fragment and parts.fragment not in parsed(target).ids:
                    broken.append(f"{page.relative_to(site)}: {link} (no id {parts.fragment})")
                todo.append(target)
    return broken, seen


@pytest.fixture(scope="module")
def runs(small_map, data_root, tmp_path_factory):
    """The nightly (2 trials a cell, recorded into a history store), the recorded suite and
    the small map."""
    out = tmp_path_factory.mktemp("publish")
    for name in ("nightly", "recorded"):
        r = subprocess.run([sys.executable, "-m", "bench", f"suite={name}", "suite.trials=2",
                            "progress=false", f"out_root={out}",
                            f"hydra.run.dir={out / name}"],
                           capture_output=True, text=True, timeout=900)
        assert r.returncode in (0, 1), r.stderr[-3000:]  # 1: 2 trials do not pass the check
    return {"nightly": out / "nightly", "recorded": out / "recorded", "map": small_map,
            "history": out / "history.sqlite"}


def _publish(runs, site, *names):
    return subprocess.run([*REPORTS, "publish", *(str(runs[n]) for n in names), "--out",
                           str(site), "--history", str(runs["history"])],
                          capture_output=True, text=True, timeout=600)


def test_one_site_whose_index_links_every_page_and_no_link_is_broken(runs, tmp_path):
    site = tmp_path / "site"
    r = _publish(runs, site, "nightly", "recorded", "map")
    assert r.returncode == 0, r.stderr
    broken, reached = broken_links(site)
    assert broken == []
    pages = set(site.rglob("*.html"))
    assert {p.resolve() for p in pages} == reached  # every page is reached from the index
    names = {p.relative_to(site).as_posix() for p in pages}
    grid = runs["map"].name  # a run's pages are under its folder's name
    assert names == {"index.html", "history.html", "runs/nightly/report.html",
                     "runs/recorded/report.html", f"runs/{grid}/map.html"}
    index = parsed(site / "index.html").links
    assert "runs/recorded/report.html#leaderboard" in index and "history.html" in index
    # the nightly's report links the published history page
    assert "../../history.html" in parsed(site / "runs" / "nightly" / "report.html").links
    text = (site / "index.html").read_text()
    assert "regression check: " in text and "map: 8 grid points" in text


def test_publishing_again_adds_runs_and_keeps_the_pages_there(runs, tmp_path):
    site = tmp_path / "site"
    assert _publish(runs, site, "map").returncode == 0
    grid = runs["map"].name
    page = site / "runs" / grid / "map.html"
    before = (page.read_bytes(), page.stat().st_mtime_ns)
    r = _publish(runs, site, "map", "recorded")
    assert r.returncode == 0, r.stderr
    assert f"already published, kept as it was: {grid}" in r.stdout
    assert (page.read_bytes(), page.stat().st_mtime_ns) == before
    ids = [e["id"] for e in json.loads((site / "site.json").read_text())]
    assert ids == [grid, "recorded"]
    assert broken_links(site)[0] == []


def test_a_folder_that_is_not_a_site_is_refused(runs, tmp_path):
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    r = _publish(runs, tmp_path / "other", "map")
    assert r.returncode == 2 and "not a site of this harness" in r.stderr
    assert [p.name for p in (tmp_path / "other").iterdir()] == ["notes.txt"]


def test_the_link_walker_finds_a_broken_link(tmp_path):
    (tmp_path / "index.html").write_text('<a href="runs/x/report.html">x</a> '
                                         '<a href="#top">top</a> <img src="/abs.png">')
    broken, _ = broken_links(tmp_path)
    assert sorted(broken) == ["index.html: #top (no id top)",
                              "index.html: /abs.png is not relative",
                              "index.html: runs/x/report.html (no such file in the site)"]
