"""A method that ran elsewhere, entered into a benchmark run as its reconstructions and
scored here by the harness's own scoring (bench.scoring).

    python -m reports submit FOLDER --benchmark RUN

FOLDER holds `submission.yaml` (`name`, `description`, `link`; any other key, a score
above all, is ignored) and one NPZ per sequence of RUN it reconstructed, any file name:

- the keys of the saved reconstructions (`rec_points3d` (N, 3), optionally `rec_R`
  (M, 3, 3), `rec_t` (M, 3), `rec_images` (M, N, 2)), or those of a `method=command`
  program's output (`points3d`, `R`, `t`, `images`), NaN where not reconstructed (a file
  with any `rec_` key or `tracks_true` is read as a saved reconstruction, whose
  `points3d`, `R`, `t` are the truth, ignored);
- and `tracks` (M, N, 2): the tracks of the sequence it reconstructed, as it was given
  them. Their digest names the sequence: a file belongs to a sequence of RUN when its
  tracks are those of one of RUN's saved reconstructions (RUN ran with save=true).

Every trial of every sequence of RUN needs its file. Each reconstruction is scored against
the truth kept in RUN's own saved files, never the submission's (its truth keys and scores
are ignored). The method joins RUN's results.csv as rows of its own (`run_params` holds
`"submitted": LINK`, `method_params` the description), its reconstructions join RUN's
reconstructions/, and RUN's leaderboard is written again, the method marked `submitted`.
A refusal (an unknown sequence, a missing trial, a malformed array, a name RUN has) is one
line, and nothing is added.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from bench import scoring
from bench.kernel import file_name, reconstruction_file
from bench.types import InputError, Reconstruction, Sequence, Truth, check_array
from reports.leaderboard.board import saved_reconstructions, write_leaderboard
from reports.pages.report import build
from reports.results import RESULTS_FILE, SCORED, load_raw, read_table

log = logging.getLogger(__name__)

SUBMISSION_FILE = "submission.yaml"
FIELDS = ("name", "description", "link")
#: The reconstruction's keys in a saved reconstruction, and in a method=command output.
SAVED_KEYS = ("rec_points3d", "rec_R", "rec_t", "rec_images")
COMMAND_KEYS = ("points3d", "R", "t", "images")
#: What a results row of a submission leaves empty besides its time measurements (the
#: columns named *seconds): nothing the harness did not measure.
EMPTY = ("error", "iterations", "converged", "ml_ratio", "completion_px", "reproj_px")


@dataclass
class Target:
    """A sequence of the benchmark run: its labels and trial, its template row (text), and
    its saved file (with the truth)."""

    dataset: str
    trial: str
    row: dict
    path: Path


def tracks_digest(tracks: np.ndarray) -> str:
    """A digest of tracks (M, N, 2): what names the sequence a submitted file reconstructed."""
    tracks = np.ascontiguousarray(tracks, dtype=np.float64)
    return hashlib.sha256(repr(tracks.shape).encode() + tracks.tobytes()).hexdigest()[:16]


def _arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an NPZ; InputError in one line when it is not one."""
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not an .npz archive (a zip of .npy arrays)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: cannot read its arrays ({' '.join(str(exc).split())})") \
            from None


def read_submission(folder: Path) -> tuple[dict, list[Path]]:
    """(the YAML's name, description and link; the NPZ files) of a submission folder."""
    meta_path = folder / SUBMISSION_FILE
    if not meta_path.is_file():
        raise InputError(f"{folder}: no {SUBMISSION_FILE} (with {', '.join(FIELDS)}); a "
                         "submission is that file and one NPZ per sequence")
    try:
        meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"{meta_path}: not YAML ({' '.join(str(exc).split())})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{meta_path}: expected a mapping of {', '.join(FIELDS)}")
    lacking = [k for k in FIELDS if not isinstance(meta.get(k), str) or not meta[k].strip()]
    if lacking:
        raise InputError(f"{meta_path}: {', '.join(lacking)} missing or not text; it needs "
                         f"{', '.join(FIELDS)}")
    ignored = sorted(set(meta) - set(FIELDS))
    if ignored:
        log.warning("%s: ignored %s: the harness scores the reconstructions itself",
                    meta_path, ", ".join(ignored))
    file_name(meta["name"], "")  # a name that cannot be a file name is refused here
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise InputError(f"{folder}: no .npz files; give one per sequence of the benchmark")
    return {k: meta[k].strip() for k in FIELDS}, files


def targets(run: Path, raw: pd.DataFrame) -> dict[str, list[Target]]:
    """{tracks digest: the run's sequences with those tracks} (a sequence and trial each,
    from the scored rows that have a saved reconstruction)."""
    saved = saved_reconstructions(run)
    found: dict[tuple[str, str], Target] = {}
    for row in raw.to_dict("records"):
        key = (row["dataset"], row["trial"])
        if key in found or row["status"] not in SCORED:
            continue
        label = row["method"].split(" (", 1)[0]  # as leaderboard.board names the files
        paths = saved.get(reconstruction_file(row["dataset"], label, int(row["trial"]),
                                              row["config_digest"]), [])
        if len(paths) == 1:
            found[key] = Target(row["dataset"], row["trial"], row, paths[0])
    sequences = set(zip(raw.loc[raw["status"] != "skipped", "dataset"],
                        raw.loc[raw["status"] != "skipped", "trial"]))
    unsaved = sorted(sequences - set(found))
    if not found or unsaved:
        what = (f"{unsaved[0][0]} trial {unsaved[0][1]} has" if found else "none has")
        raise InputError(f"{run}: {what} a saved reconstruction to score a submission "
                         "against; run the benchmark with save=true")
    by_digest: dict[str, list[Target]] = {}
    for target in found.values():
        by_digest.setdefault(tracks_digest(_arrays(target.path)["tracks"]), []).append(target)
    return by_digest


def _sequence(saved: dict) -> Sequence:
    """The benchmark's sequence, with its truth, from its saved reconstruction."""
    truth = Truth(*(saved.get(k) for k in ("points3d", "R", "t", "tracks_true")))
    size = saved.get("image_size")
    return Sequence(str(saved["name"]), saved["tracks"], K=saved.get("K"),
                    truth=truth if any(v is not None for v in vars(truth).values()) else None,
                    image_size=None if size is None else tuple(float(v) for v in size))


def _reconstruction(path: Path, arrays: dict, M: int, N: int) -> Reconstruction:
    """The submitted reconstruction (saved keys, else command keys), shapes checked."""
    # a saved reconstruction holds the truth under the command keys' names (points3d, R,
    # t): a file with any rec_ key or tracks_true is one, and must hold rec_points3d
    saved = "tracks_true" in arrays or any(k.startswith("rec_") for k in arrays)
    keys = SAVED_KEYS if saved else COMMAND_KEYS
    if keys[0] not in arrays:
        raise InputError(f"{path}: no {keys[0]} (found keys: {', '.join(arrays) or 'none'}); "
                         f"give {SAVED_KEYS[0]} (a saved reconstruction's keys) or "
                         f"{COMMAND_KEYS[0]} (a method=command output's)")
    shapes = dict(zip(keys, [(N, 3), (M, 3, 3), (M, 3), (M, N, 2)]))
    try:
        got = {k: check_array(k, arrays[k], shapes[k], allow_nan=True)
               for k in keys if k in arrays}
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    points, R, t, images = (got.get(k) for k in keys)
    rec = Reconstruction(points, R, t, images)
    try:
        rec.validate(M, N)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return rec


def _row(target: Target, meta: dict, scores: dict) -> dict:
    """The submission's results row (text) of one sequence: the template's sequence and
    identity fields, the harness's scores, the submission's name and link."""
    row = dict(target.row)
    run_params = dict(json.loads(row["run_params"] or "{}"), **{"method._target_": None,
                                                                "submitted": meta["link"]})
    status = "partial" if scores["coverage"] < 1 else "ok"
    row.update({c: "" for c in row if c in EMPTY or c.endswith("seconds")})
    row.update(method=meta["name"], status=status, info="{}",
               method_params=json.dumps({"description": meta["description"]}, sort_keys=True),
               run_params=json.dumps(run_params, sort_keys=True),
               # one identity per method and dataset config, as a run's cell has
               config_digest=hashlib.sha256(json.dumps(
                   [meta["name"], row["dataset"], row["dataset_params"], row["seed"],
                    run_params.get("data")]).encode()).hexdigest()[:16])
    if status == "partial":
        row["error"] = "part of the sequence not reconstructed"
    for k, v in scores.items():
        if k in row:
            row[k] = _text(v)
    return row


def _text(value) -> str:
    """A score as results.csv writes it: empty for None/NaN, repr of floats, true/false."""
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return ""
    if isinstance(value, bool):
        return str(value)
    return repr(float(value)) if isinstance(value, float) else str(value)


def submit(folder: str | Path, run: str | Path) -> dict:
    """Score the submission in `folder` against the benchmark `run` and add it there (see
    the module docstring). Returns {"method", "rows", "leaderboard": path}."""
    folder, run = Path(folder), Path(run)
    table = run / RESULTS_FILE
    if not table.is_file():
        raise InputError(f"{run}: no {RESULTS_FILE}; give the run folder of a benchmark "
                         "(e.g. python -m bench suite=recorded)")
    meta, files = read_submission(folder)
    raw = read_table(table)
    if meta["name"] in set(raw["method"]):
        raise InputError(f"{run}: already holds a method named {meta['name']!r}; give the "
                         "submission another name")
    by_digest = targets(run, load_raw(table))
    rows, recs, seen = [], [], {}
    for path in files:
        arrays = _arrays(path)
        if "tracks" not in arrays:
            raise InputError(f"{path}: no `tracks`; a submitted file holds the tracks of the "
                             "sequence it reconstructed, as it was given them")
        digest = tracks_digest(arrays["tracks"])
        if digest not in by_digest:
            raise InputError(f"{path}: its tracks are not those of any sequence of {run} "
                             f"(valid: the {len(by_digest)} sequences of its saved "
                             "reconstructions)")
        for target in by_digest[digest]:
            key = (target.dataset, target.trial)
            if key in seen:
                raise InputError(f"{path} and {seen[key]}: both reconstruct {target.dataset} "
                                 f"trial {target.trial}; give one file per sequence")
            seen[key] = path
            saved = _arrays(target.path)
            sequence = _sequence(saved)
            rec = _reconstruction(path, arrays, sequence.frames, sequence.points)
            scores = scoring.score(sequence, rec)
            rows.append(_row(target, meta, scores))
            recs.append((target, saved, rec))
    expected = {(t.dataset, t.trial) for ts in by_digest.values() for t in ts}
    lacking = sorted(expected - set(seen))
    if lacking:
        raise InputError(f"{folder}: no file for {len(lacking)} of the {len(expected)} "
                         f"sequences of {run}, e.g. {lacking[0][0]} trial {lacking[0][1]}; "
                         "every trial needs its reconstruction")
    _add(run, raw, rows, recs, meta)
    paths = write_leaderboard(run)
    build(run)  # report.html with the leaderboard as it now is
    return {"method": meta["name"], "rows": len(rows), "leaderboard": paths["md"]}


def _add(run: Path, raw: pd.DataFrame, rows: list[dict], recs: list, meta: dict) -> None:
    """Write the submission's reconstructions and rows into the run: the files under
    temporary names first, then renamed, results.csv last (replaced whole)."""
    folder = run / "reconstructions"
    folder.mkdir(exist_ok=True)
    moves = []
    try:
        for (target, saved, rec), row in zip(recs, rows):
            path = folder / reconstruction_file(target.dataset, meta["name"],
                                                int(target.trial), row["config_digest"])
            tmp = path.with_suffix(".submitted.tmp.npz")
            # the benchmark's sequence and truth, with the submitted arrays as its own
            arrays = {k: v for k, v in saved.items() if k not in SAVED_KEYS}
            arrays.update({k: v for k, v in zip(SAVED_KEYS, (rec.points, rec.R, rec.t,
                                                             rec.fitted)) if v is not None})
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
            moves.append((tmp, path))
        out = pd.concat([raw, pd.DataFrame(rows, columns=raw.columns)], ignore_index=True)
        tmp_table = run / f".{RESULTS_FILE}.submitted.tmp"
        out.to_csv(tmp_table, index=False)
    except BaseException:
        for tmp, _ in moves:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, path in moves:
        os.replace(tmp, path)
    os.replace(tmp_table, run / RESULTS_FILE)
    (run / "submissions").mkdir(exist_ok=True)
    (run / "submissions" / file_name(meta["name"], ".yaml")).write_text(
        yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
