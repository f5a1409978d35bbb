"""Fetch the recorded datasets into the data root, checked against a pinned SHA-256 registry.

The registry (`registry.tsv`, package data) lists every file: its path under the data root,
its size in bytes, its SHA-256, its public URL (pinned to a commit) and the datasets it
belongs to; `citations.tsv` gives each dataset's citation. Downloads go through pooch: each
file is streamed to a temporary file beside its target, checked, and only then renamed, so
an interrupted or corrupted download never leaves a file that passes as valid.

The data root is `BENCH_DATA_ROOT` when set, otherwise a per-user cache folder
(`~/.cache/affine-bench` on Linux). `BENCH_DATA_MIRROR=URL` fetches every file from URL +
the path of its registry URL (everything after the host). Image files (.pgm, .ppm, .jpg,
.png), which only the image-sequence datasets read (datasets/images.py), are fetched only when
asked (`images=True`). Nothing here runs unless asked: the loaders never download.
"""
from __future__ import annotations

import csv
import logging
import os
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Iterable
from urllib.parse import urlsplit

import platformdirs

from bench.types import ConfigError, HarnessError

log = logging.getLogger(__name__)

ROOT_ENV = "BENCH_DATA_ROOT"
MIRROR_ENV = "BENCH_DATA_MIRROR"
CACHE_NAME = "affine-bench"
IMAGE_SUFFIXES = (".pgm", ".ppm", ".jpg", ".png")


class FetchError(HarnessError):
    """A download failed or did not match its checksum (nothing of it was kept)."""

    exit_code = 2


@dataclass(frozen=True)
class Entry:
    """One registered file: `path` under the data root, its size in bytes, SHA-256 and URL."""

    path: str
    size: int
    sha256: str
    url: str
    datasets: tuple[str, ...]

    @property
    def image(self) -> bool:
        return self.path.endswith(IMAGE_SUFFIXES)


def _table(name: str) -> list[dict[str, str]]:
    text = resources.files(__package__).joinpath(name).read_text(encoding="utf-8")
    return list(csv.DictReader(text.splitlines(), delimiter="\t"))


@lru_cache(maxsize=None)
def registry() -> tuple[Entry, ...]:
    """Every registered file, in the registry's order."""
    return tuple(Entry(row["path"], int(row["bytes"]), row["sha256"], row["url"],
                       tuple(row["datasets"].split(","))) for row in _table("registry.tsv"))


@lru_cache(maxsize=None)
def citations() -> dict[str, str]:
    """Dataset name -> citation, in the order `python -m datasets list` shows them."""
    return {row["name"]: row["citation"] for row in _table("citations.tsv")}


def names() -> list[str]:
    return list(citations())


def check_names(requested: Iterable[str]) -> list[str]:
    """The dataset names asked for (`all` for every one), or ConfigError naming the valid ones."""
    requested, valid = list(requested), f"valid: {', '.join(names())}, all"
    unknown = [n for n in requested if n not in citations() and n != "all"]
    if unknown:
        raise ConfigError(f"unknown dataset {unknown[0]!r}; {valid}")
    if not requested:
        raise ConfigError(f"name the datasets to fetch; {valid}")
    return names() if "all" in requested else list(dict.fromkeys(requested))


def files(datasets: Iterable[str], images: bool = False) -> list[Entry]:
    """The registered files of `datasets` (each once), images only when asked."""
    wanted = set(datasets)
    return [e for e in registry() if wanted.intersection(e.datasets) and (images or not e.image)]


def default_root() -> Path:
    """The per-user cache folder used when BENCH_DATA_ROOT is not set (platformdirs, as
    pooch.os_cache: ~/.cache/affine-bench on Linux, XDG_CACHE_HOME respected)."""
    return Path(platformdirs.user_cache_dir(CACHE_NAME))


def data_root(root: str | os.PathLike | None = None) -> Path:
    """`root` if given, else BENCH_DATA_ROOT, else default_root()."""
    chosen = root or os.environ.get(ROOT_ENV) or default_root()
    return Path(os.path.expanduser(str(chosen)))


def source_url(entry: Entry, mirror: str | None = None) -> str:
    """The entry's URL, or `mirror` + the URL's path when a mirror is given."""
    if not mirror:
        return entry.url
    if urlsplit(mirror).scheme not in ("http", "https", "ftp"):
        raise ConfigError(f"{MIRROR_ENV}={mirror!r}; expected an http://, https:// or ftp:// URL")
    return mirror.rstrip("/") + urlsplit(entry.url).path


def missing(root: str | os.PathLike, entries: Iterable[Entry]) -> list[Entry]:
    """The entries not present under `root` with their registered size and SHA-256."""
    import pooch

    def valid(path: Path, entry: Entry) -> bool:
        return (path.is_file() and path.stat().st_size == entry.size
                and pooch.file_hash(str(path), alg="sha256") == entry.sha256)

    return [e for e in entries if not valid(Path(root) / e.path, e)]


def _reason(exc: Exception) -> str:
    import requests

    if getattr(exc, "response", None) is not None:
        return f"HTTP {exc.response.status_code}"
    for kind, text in ((requests.Timeout, "timed out"), (requests.ConnectionError, "no connection"),
                       (requests.exceptions.ChunkedEncodingError, "the transfer broke off")):
        if isinstance(exc, kind):
            return text
    return type(exc).__name__


def _prune(folder: Path, root: Path) -> None:
    """Remove `folder` and its parents up to `root` while they are empty (after a failure)."""
    while folder != root and root in folder.parents and not any(folder.iterdir()):
        folder.rmdir()
        folder = folder.parent


def fetch(datasets: Iterable[str], root: str | os.PathLike | None = None, images: bool = False,
          retries: int = 2, progress: bool | None = None) -> tuple[int, int]:
    """Download the files of `datasets` that are missing or invalid under the data root.

    Returns (files downloaded, files already there). Raises FetchError (one line naming the
    file, its URL and what to do) at the first download that fails or does not match its
    checksum; files fetched before it stay (they are valid), nothing of the failed one does.
    """
    import pooch
    import requests
    from tqdm import tqdm

    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError(f"retries={retries!r}; expected an integer >= 0")
    chosen = check_names(datasets)
    pooch.get_logger().setLevel(logging.WARNING)  # one progress bar, not a line per file
    root = data_root(root).resolve()
    mirror = os.environ.get(MIRROR_ENV)
    entries = files(chosen, images)
    todo = missing(root, entries)
    store = pooch.create(path=root, base_url="", retry_if_failed=retries,
                         registry={e.path: f"sha256:{e.sha256}" for e in todo},
                         urls={e.path: source_url(e, mirror) for e in todo})
    with tqdm(total=sum(e.size for e in todo), unit="B", unit_scale=True, desc="fetch",
              leave=False, disable=None if progress is None else not progress) as bar:
        for entry in todo:
            target, url = root / entry.path, store.get_url(entry.path)
            log.debug("fetching %s from %s", entry.path, url)
            try:
                store.fetch(entry.path)
            except ValueError:  # pooch: the downloaded file's SHA-256 differs
                _prune(target.parent, root)
                raise FetchError(
                    f"{entry.path}: the download from {url} does not match its SHA-256 "
                    f"{entry.sha256}; it was discarded (try again, or place a verified copy at "
                    f"{target})") from None
            except requests.RequestException as exc:
                _prune(target.parent, root)
                raise FetchError(
                    f"{entry.path}: cannot download {url} ({_reason(exc)}); to work offline, place "
                    f"the file by hand at {target} ({entry.size} bytes, sha256 {entry.sha256}) or "
                    f"set {MIRROR_ENV}=URL") from None
            except OSError as exc:
                raise FetchError(f"{entry.path}: cannot write {target} ({exc.strerror or exc}); "
                                 f"choose another data root with {ROOT_ENV}=PATH") from None
            target.chmod(0o644)  # pooch's temporary file was private to this user
            bar.update(entry.size)
    return len(todo), len(entries) - len(todo)
