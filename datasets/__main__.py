"""python -m datasets: fetch the recorded datasets, list them (docs/fetching.md), or make
a sequence file from images or a video (docs/datasets.md).

    python -m datasets fetch NAME ... | all  [--images] [--data-root PATH] [--retries N]
    python -m datasets list                   (or: python -m datasets fetch --list)
    python -m datasets quality [SCENE ...] [--data-root PATH] [--cache DIR]
    python -m datasets tracks FOLDER_OR_VIDEO --out SEQ.npz  [--matching ...] [--overlap N]
                              [--min-views N] [--max-px PX] [--step K] [--max-frames N]
                              [--frames START-STOP] [--cache DIR]

Exit status 0 on success, 2 with one line on stderr for an unknown name, a failed or
corrupted download, an unwritable data root, or images that give no tracks.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import fields

import numpy as np

from bench.types import ConfigError, HarnessError
from datasets.fetch import check_names, citations, data_root, fetch, files, missing, names
from datasets.images import CACHE_ENV, MATCHING, Options, make_tracks
from datasets.seqfile import save_sequence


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
    make = sub.add_parser("tracks", help="track points through a folder of images or a video "
                          "and write the sequence file")
    make.add_argument("source", metavar="FOLDER_OR_VIDEO")
    make.add_argument("--out", required=True, help="the sequence file to write (.npz, or a "
                      "CSV folder)")
    default = Options()
    make.add_argument("--matching", choices=MATCHING, default=default.matching,
                      help="sequential: each frame with the next --overlap ones (ordered "
                      "frames); exhaustive: every pair (small unordered sets)")
    for flag, kind, text in (
            ("--overlap", int, "frames matched after each frame (sequential)"),
            ("--min-views", int, "frames a track must be seen in"),
            ("--max-px", float, "distance in pixels within which the multi-view geometry "
             "must explain an observation"),
            ("--max-features", int, "SIFT keypoints per frame at most"),
            ("--step", int, "a video: every step-th frame"),
            ("--max-frames", int, "a video: at most this many frames"),
            ("--seed", int, "seed of the geometric verification and the checks"),
            ("--frames", str, "a folder's frames by number: a range start-stop (both "
             "included)")):
        key = flag[2:].replace("-", "_")
        make.add_argument(flag, type=kind, default=getattr(default, key),
                          help=f"{text} (default {getattr(default, key)})")
    make.add_argument("--cache", help=f"cache folder (default: {CACHE_ENV}, else the "
                      "per-user cache)")
    make.add_argument("--no-progress", action="store_true", help="no progress bars")
    check = sub.add_parser("quality", help="the tracks of the data root's image scenes against "
                           "their true cameras, as a markdown table")
    check.add_argument("scenes", nargs="*", metavar="SCENE", help="house_images, "
                       "merton_images, temple_images, dinoring_images, rotdino_images (default: "
                       "all, each with its default frames)")
    check.add_argument("--data-root", help="default: BENCH_DATA_ROOT, else the per-user cache")
    check.add_argument("--cache", help=f"cache folder (default: {CACHE_ENV}, else the "
                       "per-user cache)")
    return parser


def quality(args) -> int:
    from datasets.imagescenes import SCENES, SceneImages, quality_table

    unknown = [s for s in args.scenes if s not in SCENES]
    if unknown:
        raise ConfigError(f"unknown scene {unknown[0]!r}; valid: {', '.join(SCENES)}")
    sequences = [SceneImages(root=args.data_root, scene=scene, cache=args.cache).sequence()
                 for scene in args.scenes or SCENES]
    print("\n".join(quality_table(sequences)))
    return 0


def tracks(args) -> int:
    options = Options(**{f.name: getattr(args, f.name) for f in fields(Options)})
    seq = make_tracks(args.source, options, args.cache,
                      progress=False if args.no_progress else None)
    save_sequence(seq, args.out)
    views = seq.observed().sum(axis=0)
    print(f"{args.out}: {seq.frames} frames, {seq.points} tracks (seen in {np.median(views):g} "
          f"frames on median, {views.max()} at most), image {seq.meta['image_size'][0]} x "
          f"{seq.meta['image_size'][1]}; cached in {seq.meta['cache']}")
    return 0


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
    try:
        if args.command == "tracks":
            return tracks(args)
        if args.command == "quality":
            return quality(args)
        root = data_root(args.data_root)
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
