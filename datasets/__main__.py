"""python -m datasets: fetch the recorded datasets, or list them (docs/fetching.md).

    python -m datasets fetch NAME ... | all  [--images] [--data-root PATH] [--retries N]
    python -m datasets list                   (or: python -m datasets fetch --list)

Exit status 0 on success, 2 with one line on stderr for an unknown name, a failed or
corrupted download, or an unwritable data root.
"""
from __future__ import annotations

import argparse
import sys

from bench.types import HarnessError
from datasets.fetch import check_names, citations, data_root, fetch, files, missing, names


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line and exit 2, not the usage text
        print(f"error: {message}; see python -m datasets --help", file=sys.stderr)
        sys.exit(2)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m datasets", description="Fetch or list the recorded "
                     "datasets (checked against their SHA-256).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    get = sub.add_parser("fetch", help="download datasets into the data root")
    get.add_argument("names", nargs="*", metavar="NAME",
                     help=f"{', '.join(names())}, or all")
    get.add_argument("--list", action="store_true", help="list the datasets instead")
    get.add_argument("--images", action="store_true",
                     help="also fetch the image files (.pgm, .ppm, .jpg, .png), which "
                     "only the image-sequence datasets read")
    get.add_argument("--retries", type=int, default=2, help="retries per file (default 2)")
    for p in (get, sub.add_parser("list", help="name, size, fetched or not, citation")):
        p.add_argument("--data-root", help="default: BENCH_DATA_ROOT, else the per-user cache")
    return parser


def _size(entries) -> str:
    total = sum(e.size for e in entries)
    return "-" if not entries else f"{total / 1e3:.0f} kB" if total < 1e6 else \
        f"{total / 1e6:.1f} MB"


def list_datasets(root) -> list[str]:
    """The lines of `python -m datasets list`: one per dataset, aligned columns."""
    rows = [("name", "files", "size", "images", "fetched", "citation")]
    for name, citation in citations().items():
        data = files([name])
        images = [e for e in files([name], images=True) if e.image]
        absent = len(missing(root, data))
        state = "yes" if not absent else "no" if absent == len(data) else \
            f"partly ({len(data) - absent}/{len(data)})"
        rows.append((name, str(len(data)), _size(data), _size(images), state, citation))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = ["  ".join([c.ljust(w) for c, w in zip(r, widths)] + [r[5]]) for r in rows]
    return [f"data root: {root}"] + lines


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    root = data_root(args.data_root)
    try:
        if args.command == "list" or args.list:
            print("\n".join(list_datasets(root)))
            return 0
        chosen = check_names(args.names)
        done, present = fetch(chosen, root, images=args.images, retries=args.retries)
    except HarnessError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    print(f"{', '.join(chosen)}: {done} files downloaded, {present} already there, in {root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
