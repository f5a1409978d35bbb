"""Advice for your own footage (suite=advise, docs/advice.md): which camera model to trust
on a sequence without truth.

1. The sequence: trial 0 of the command line's dataset (`dataset=images dataset.path=` a
   folder of photos or a video, `dataset=file dataset.path=` a sequence file, or any other).
2. COLMAP's reconstruction of it, the reference: `mode=images` on a sequence made from
   images (the mapper on the images themselves, methods.colmap_images), `mode=mapper` on
   tracks alone. A sequence from images without K gets the images mode's estimate of K, for
   COLMAP's scores and every method; tracks alone without K cannot be advised on (exit 2).
3. reference.npz (a sequence file): the tracks that COLMAP placed, with K, and its points
   as their truth (and its poses, when it registered every frame); reconstructions/colmap-0.npz: its
   reconstruction as the runner saves one (the poses with NaN rows where a frame was not
   registered).
4. Every method of the suite on those tracks (missing=complete), scored against COLMAP (dataset
   label `LABEL vs colmap`, run_params `scored_against: colmap`), its reconstruction saved
   as reconstructions/METHOD-0.npz; on data with truth, also scored against the truth
   (`LABEL vs truth`), and COLMAP itself too.
5. advice.json (what the pages need to know of the input) and reports.advice's pages:
   advice.md, advice.csv, advice.html.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from bench.app import CellConfigs
from bench.cache import SuiteCache
from bench.kernel import file_name, label
from bench.records import ResultsFile
from bench.runner import (build, cell_template, resolve_init, run_trial, save_reconstruction,
                          trial_rng, whole_number)
from bench.types import MIN_POINTS, ConfigError, InputError, Sequence, Truth

log = logging.getLogger(__name__)


def colmap_mode(sequence: Sequence) -> str:
    """COLMAP's mode for the reference: on the images where the sequence was made from them."""
    return "images" if sequence.meta.get("colmap_database") else "mapper"


def reference_sequence(sequence: Sequence, K: np.ndarray, result,
                       placed: np.ndarray) -> Sequence:
    """The tracks that COLMAP placed, with K, and its points as their truth, with its poses
    where it registered every frame (a truth has no gaps)."""
    posed = np.isfinite(result.R).all() and np.isfinite(result.t).all()
    return Sequence(f"{sequence.name} (COLMAP)", sequence.tracks[:, placed], K,
                    truth=Truth(points=result.points[placed], R=result.R if posed else None,
                                t=result.t if posed else None),
                    meta={"reference": "colmap"}, image_size=image_size(sequence))


def image_size(sequence: Sequence) -> tuple[float, float] | None:
    """The frames' size (width, height) in pixels where the data says it."""
    size = sequence.image_size or sequence.meta.get("image_size")
    return None if size is None else (float(size[0]), float(size[1]))


def run_advice(cfg: DictConfig, out_dir: Path) -> int:
    """Steps 1-5 of the module docstring into `out_dir`."""
    from datasets.seqfile import save_sequence
    from reports.advice import INPUT, REFERENCE, TRUTH, write_advice

    suite = cfg.suite
    seed = whole_number(cfg, "seed", 0)
    if (out_dir / "results.csv").exists():
        raise ConfigError(f"{out_dir} already holds results; an advice run needs a folder of "
                          "its own (hydra.run.dir=NEW_FOLDER)")
    hc = HydraConfig.get()
    dataset_label = label("dataset", hc.runtime.choices["dataset"], list(hc.overrides.task))
    task = list(hc.overrides.task)
    base = [o for o in task if o.split("=", 1)[0].lstrip("+~").split(".")[0]
            not in ("suite", "method", "dataset", "missing", "trials")]
    # the command line's dataset, with its own overrides after the choice
    data = [f"dataset={hc.runtime.choices['dataset']}",
            *(o for o in task if o.startswith("dataset."))]
    configs, cache = CellConfigs(base), SuiteCache()

    def cell(method: str, *more: str) -> DictConfig:
        return configs([f"method={method}", *data, "missing=complete", "trials=1", *more])

    first_cfg = cell("colmap")
    dataset = build(first_cfg.dataset, f"dataset {dataset_label!r}")
    sequence = dataset.sequence(trial_rng(seed, 0))  # bad data fails here: exit 2
    mode = colmap_mode(sequence)
    if mode == "mapper" and sequence.K is None:
        raise InputError(f"sequence {sequence.name!r} has tracks without K and no images: "
                         "COLMAP cannot make the reference; give K in the sequence file, "
                         "or the folder or video it was made from (dataset=images)")
    stochastic = getattr(dataset, "stochastic", True)
    results = ResultsFile(out_dir / "results.csv")
    colmap_cfg = cell("colmap", f"method.mode={mode}")
    colmap = build(colmap_cfg.method, "method 'colmap'")
    template = cell_template(colmap_cfg, "colmap", f"{dataset_label} vs truth", sequence,
                             stochastic, None, scored_against="truth")
    colmap_record, result = run_trial(colmap, sequence, dict(template, trial=0), "complete")
    if result is None:
        raise InputError(f"COLMAP could not reconstruct {sequence.name!r}, so there is no "
                         f"reference to advise against: {colmap_record.error}")
    placed = np.flatnonzero(np.isfinite(result.points).all(axis=1))
    if len(placed) < MIN_POINTS:
        raise InputError(f"COLMAP placed {len(placed)} of the {sequence.points} tracks of "
                         f"{sequence.name!r} (at least {MIN_POINTS} needed to advise)")
    K = sequence.K if sequence.K is not None else np.asarray(result.info["K"])
    has_truth = sequence.truth is not None and sequence.truth.points is not None
    if has_truth:
        results.append(colmap_record)
    reference = reference_sequence(sequence, K, result, placed)
    truth_seq = Sequence(sequence.name, sequence.tracks, K, sequence.principal_point,
                         sequence.truth, dict(sequence.meta), image_size(sequence))
    folder = out_dir / "reconstructions"
    folder.mkdir(exist_ok=True)
    save_reconstruction(folder / file_name("colmap-0", ".npz"), truth_seq, result)
    # the methods run on the tracks COLMAP placed, and are scored there against both
    truth_seq = truth_seq.subset(placed)
    save_sequence(reference, out_dir / REFERENCE)
    if has_truth:
        save_sequence(truth_seq, out_dir / TRUTH)
    for name in suite.methods:
        method_cfg = cell(name)
        method = resolve_init(build(method_cfg.method, f"method {name!r}"), configs.method,
                              "complete")
        for against, seq in (("colmap", reference), ("truth", truth_seq)):
            if against == "truth" and not has_truth:
                continue
            template = cell_template(method_cfg, name, f"{dataset_label} vs {against}",
                                     sequence, stochastic, None, scored_against=against)
            record, result = run_trial(method, seq, dict(template, trial=0), "complete",
                                       cache=cache)
            results.append(record)
            if against == "colmap" and result is not None:
                save_reconstruction(folder / file_name(f"{name}-0", ".npz"), seq, result)
    results.sync()
    meta = {"dataset": dataset_label, "sequence": sequence.name, "colmap_mode": mode,
            "frames": sequence.frames, "points": sequence.points,
            "image_size": image_size(sequence), "K_estimated": sequence.K is None,
            "truth": has_truth, "source": str(sequence.meta.get("image_dir")
                                              or sequence.meta.get("path") or ""),
            "colmap": {"status": colmap_record.status, "error": colmap_record.error,
                       "fit_px": colmap_record.fit_px, "points": colmap_record.points}}
    (out_dir / INPUT).write_text(json.dumps(meta, indent=1) + "\n")
    paths = write_advice(out_dir)
    print(Path(paths["md"]).read_text())
    print(f"advice: {out_dir}")
    return 0
