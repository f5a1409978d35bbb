"""The trial loop: one cell (a method on a dataset), many seeded trials, one record each.

Trial k of a cell draws everything random from numpy's SeedSequence([seed, k]), so any
trial can be re-run alone and the same config gives the same numbers. A failure inside a
trial becomes a `failed` record and the loop goes on; a method that cannot run on the data
gives `skipped` records with the reason.
"""
from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue
from tqdm import tqdm

from bench import guard, scoring
from bench.checks import import_target
from bench.cache import SuiteCache, timed_completion
from bench.kernel import reconstruction_file
from bench.records import (Record, ResultsFile, identity, one_line, scalar_info,
                           sequence_digest)
from bench.types import (MIN_POINTS, ConfigError, HarnessError, InputError, Method,
                         Reconstruction, Sequence, unmet_camera, unmet_needs)

log = logging.getLogger(__name__)
MISSING_CHOICES = ("block", "complete", "skip")


def trial_rng(seed: int, trial: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(trial)]))


def build(node: DictConfig, what: str, params: dict | None = None):
    """Instantiate a method or dataset config (`params`: the node resolved as a container,
    when the caller has it); bad parameters become a ConfigError.

    A config of a `_target_` and plain values is called directly with them, as Hydra's
    instantiate (with _convert_="all") would call it, for a fraction of its cost (a target
    whose module cannot be imported: ConfigError naming where Python looked); anything
    else (a nested `_target_`, `_partial_`) goes through instantiate."""
    try:
        if params is None:
            params = OmegaConf.to_container(node, resolve=True, throw_on_missing=True)
        target = _direct_target(params)
        if target is None:
            return instantiate(node, _convert_="all")
        return target(**{k: v for k, v in params.items() if k != "_target_"})
    except MissingMandatoryValue as exc:  # a `???` parameter left unset, e.g. file's path
        key = exc.full_key or "?"
        raise ConfigError(f"{what}: `{key}` must be given, e.g. {key}=...") from None
    except HarnessError:
        raise
    except InstantiationException as exc:
        cause = exc.__cause__
        if isinstance(cause, HarnessError):
            raise cause from None
        detail = one_line(cause) if cause is not None else " ".join(str(exc).split())
        raise ConfigError(f"{what} ({node.get('_target_', '?')}): {detail}") from None
    except Exception as exc:  # noqa: BLE001 - the target's own error, as instantiate's
        raise ConfigError(f"{what} ({node.get('_target_', '?')}): {one_line(exc)}") from None


def _direct_target(params) -> type | None:
    """The class or function that `params` names, when instantiate would only call it with
    the other keys; None otherwise; ConfigError when it cannot be imported."""
    if not isinstance(params, dict) or not isinstance(params.get("_target_"), str):
        return None
    if any(k.startswith("_") and k != "_target_" for k in params) or \
            "_target_" in json.dumps([v for k, v in params.items() if k != "_target_"],
                                     default=str):
        return None
    return import_target(params["_target_"])


def build_once(node: DictConfig, what: str, built: dict | None, *context):
    """build(node, what), or the object built before from an equal config (and equal
    `context`: what else the caller sets on it) when `built` (a suite's cache: instantiate
    costs milliseconds a call) holds it. A method or dataset object serves every trial of a
    cell already, each trial alone (trial_rng); on an error nothing is kept, and build
    raises it."""
    if built is None:
        return build(node, what)
    try:
        params = OmegaConf.to_container(node, resolve=True, throw_on_missing=True)
        key = (what.split()[0], json.dumps(params, sort_keys=True, default=str), *context)
    except Exception:  # noqa: BLE001 - e.g. a `???` left unset: build says what
        return build(node, what)
    if key not in built:
        built[key] = build(node, what, params)
    return built[key]


def whole_number(cfg: DictConfig, key: str, minimum: int) -> int:
    """cfg[key] as an int >= minimum, or ConfigError naming the key."""
    value = cfg.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{key}={value!r}; it must be an integer >= {minimum}")
    return value


def trial_subset(cfg: DictConfig, trials: int) -> list[int]:
    """The cell's trials to run: all of range(trials), or cfg.only_trials (a list of trial
    indices in that range, e.g. the trials a bisection reruns), or ConfigError."""
    only = cfg.get("only_trials")
    if only is None:
        return list(range(trials))
    only = OmegaConf.to_container(only) if OmegaConf.is_config(only) else only
    if (not isinstance(only, list) or not only
            or not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < trials
                       for k in only)):
        raise ConfigError(f"only_trials={only!r}; give a non-empty list of trial indices "
                          f"from 0 to {trials - 1}, e.g. only_trials=[0,{trials - 1}]")
    return sorted(set(only))


def params_of(node: DictConfig) -> dict:
    return {k: v for k, v in OmegaConf.to_container(node, resolve=True).items()
            if k != "_target_"}


_rng = np.random.default_rng(0)
_REF_W, _REF_A = _rng.standard_normal((22, 50)), _rng.standard_normal((30, 6))
_REF_B, _REF_S = _rng.standard_normal(30), np.cov(_rng.standard_normal((3, 10)))
del _rng


def _reference() -> None:
    """A fixed small factorization: centring, thin SVD of a 22 x 50 matrix, a 30 x 6
    least-squares solve and a 3 x 3 eigendecomposition (the calls an affine method makes,
    mostly interpreter and call overhead at these sizes, like the methods' trials)."""
    w = _REF_W - _REF_W.mean(axis=1, keepdims=True)
    u, s, vt = np.linalg.svd(w, full_matrices=False)
    np.linalg.lstsq(_REF_A, _REF_B, rcond=None)
    np.linalg.eigh(_REF_S)
    (u[:, :3] * s[:3]) @ vt[:3]


#: The reference after a trial lasts this share of the trial's time (at least two calls):
#: under a load average of 3 to 5 on 2 cores, COLMAP's time ratio spread as little over
#: runs with a twentieth as with a tenth (docs/performance.md), at half the cost.
REF_SHARE = 0.05


def reference_seconds(seconds: float, share: float = REF_SHARE) -> float:
    """Seconds per call of a fixed small factorization (_reference, about 0.1 ms), timed
    over a block of calls lasting `share` of a trial of `seconds` (at least two calls): the
    yardstick that turns a method's time into a ratio that does not depend on the machine.
    Timed right after each trial and in proportion to it, so that it samples the load that
    a long trial met over a long enough stretch (a trial of 0.5 s gets 25 ms), at a bounded
    share of the methods' time."""
    calls, t0 = 0, time.perf_counter()
    least = share * seconds
    while True:
        _reference()
        calls += 1
        elapsed = time.perf_counter() - t0
        if calls >= 2 and elapsed >= least:
            return elapsed / calls


@dataclass
class Prepared:
    """What a method gets (`given`) and what it is scored against (`scored`)."""

    given: Sequence | None
    scored: Sequence | None
    skip: str | None = None
    completion_px: float | None = None
    kept: np.ndarray | None = None  # the points of `scored` in the sequence (None: all)
    completion_seconds: float | None = None  # what making the completion took


def prepare(sequence: Sequence, method: Method, missing: str,
            cache: SuiteCache | None = None) -> Prepared:
    """Check the method's needs and adapt incomplete tracks (docs/comparing.md, "The
    method contract"); with a suite's `cache`, equal tracks are completed once."""
    reason = unmet_camera(method, sequence)
    if reason:
        return Prepared(None, None, reason)
    if method.accepts_missing or sequence.complete():
        return Prepared(sequence, sequence)
    if missing == "block":
        keep = np.flatnonzero(sequence.observed().all(axis=0))
        if len(keep) < MIN_POINTS:
            return Prepared(None, None, f"only {len(keep)} tracks are complete (at least "
                                        f"{MIN_POINTS} needed); try missing=complete")
        block = sequence.subset(keep)
        return Prepared(block, block, kept=keep)
    if missing == "complete":
        from methods.completion import complete

        done, seconds = (timed_completion(complete, sequence.tracks) if cache is None
                         else cache.complete(sequence.tracks, complete))
        filled = Sequence(sequence.name, done.tracks, sequence.K, sequence.principal_point,
                          sequence.truth, dict(sequence.meta), sequence.image_size)
        return Prepared(filled, sequence, completion_px=done.rms_observed,
                        completion_seconds=seconds)
    return Prepared(None, None, unmet_needs(method, sequence))


def finite_or_none(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def run_trial(method: Method, sequence: Sequence, rec_template: dict, missing: str,
              bound: Method | None = None, timeout: float | None = None,
              reference: bool = False, cache: SuiteCache | None = None,
              started: float | None = None) -> tuple[Record, Reconstruction | None]:
    """Run and score one trial; every failure becomes a failed record. With `reference`,
    ref_seconds is timed right after reconstruct returns (reference_seconds); `cache`: a
    suite's (prepare). prepare_seconds is the wall time of the trial's work outside the
    method's call, its reference and the bound: from `started` (the time.perf_counter at
    which the caller began the trial, e.g. making its sequence; default: now) to the
    scored record.

    With a timeout, reconstruct runs in a child process that is killed at the limit, unless
    the method runs an outside program and keeps the limit itself (`runs_program`). The
    reconstruction returned is in the points of `sequence` (NaN rows for the points left
    out of the complete block)."""
    start = time.perf_counter() if started is None else started
    outside = 0.0  # the method's call, its reference and the bound: not the harness's work
    record = Record(**rec_template, frames=sequence.frames, points_total=sequence.points)

    def done(result: Reconstruction | None) -> tuple[Record, Reconstruction | None]:
        record.prepare_seconds = time.perf_counter() - start - outside
        return record, result

    try:
        prep = prepare(sequence, method, missing, cache)
    except HarnessError as exc:
        record.status, record.error = "failed", one_line(exc)
        return done(None)
    if prep.skip:
        record.status, record.error = "skipped", prep.skip
        return done(None)
    record.completion_px, record.completion_seconds = prep.completion_px, prep.completion_seconds
    result = None
    try:
        call = time.perf_counter()
        try:
            if method.runs_program:
                result, record.seconds = guard.call(partial(method.reconstruct,
                                                            timeout=timeout), prep.given)
            else:
                result, record.seconds = guard.call(method.reconstruct, prep.given,
                                                    timeout=timeout)
            if reference and record.seconds:  # under the same load, before anything else
                record.ref_seconds = reference_seconds(record.seconds)
        finally:
            outside += time.perf_counter() - call
        if not isinstance(result, Reconstruction):
            raise InputError(f"reconstruct returned {type(result).__name__}, "
                             "expected a Reconstruction")
        record.seconds = result.info.get("seconds", record.seconds)
        scores = scoring.score(prep.scored, result, total_points=sequence.points)
        for k, v in scores.items():
            setattr(record, k, finite_or_none(v) if k != "mirror_ok" else v)
        info = result.info
        record.iterations = info.get("iterations")
        record.converged = info.get("converged")
        record.info = scalar_info(info)
        if info.get("partial"):
            record.status = "partial"
            record.error = info.get("partial_reason", "part of the sequence not reconstructed")
    except Exception as exc:  # noqa: BLE001 - any failure of a method is a recorded value
        log.debug("trial %s failed", rec_template["trial"], exc_info=True)
        record.status, record.error = "failed", one_line(exc)
        for k in ("shape_rms", "shape_rms_mirror", "mirror_ok", "rot_err_deg", "fit_px",
                  "reproj_px", "truth_px", "truth_px_outside", "outside_entries", "points",
                  "coverage", "frame_coverage", "completeness", "auc", "ml_ratio"):
            setattr(record, k, None)
        result = None
    if bound is not None and record.shape_rms_mirror is not None:
        call = time.perf_counter()
        record.ml_ratio = ml_ratio(record.shape_rms_mirror, bound, prep.scored)
        outside += time.perf_counter() - call
    if result is not None and prep.kept is not None:
        result = in_sequence(result, prep.scored, prep.kept, sequence.points)
    return done(result)


def in_sequence(result: Reconstruction, scored: Sequence, kept: np.ndarray,
                points: int) -> Reconstruction:
    """A reconstruction of the points `kept` of a sequence of `points` points as one of all
    of them: NaN for the others; `fitted` becomes its model images (scoring.model_images)."""
    model = scoring.model_images(scored, result)
    full = np.full((points, 3), np.nan)
    full[kept] = result.points
    fitted = None
    if model is not None:
        fitted = np.full((len(model), points, 2), np.nan)
        fitted[:, kept] = model
    return Reconstruction(full, result.R, result.t, fitted, result.perspective, result.info)


def ml_ratio(error: float, bound: Method, sequence: Sequence) -> float | None:
    """A method's shape_rms_mirror (mirror-fair, as in the summaries; mirror_ok tells the
    reversal apart) over the shape_rms of the perspective ML bound on the same trial; None
    when the bound cannot be had (no truth, or it failed: the method's own record stands)."""
    try:
        ref = scoring.score(sequence, bound.reconstruct(sequence))["shape_rms"]
    except Exception as exc:  # noqa: BLE001 - the bound is an extra, not the trial
        log.warning("ml_bound: no bound for this trial (%s)", one_line(exc))
        return None
    return error / ref if ref > 0 else None


def save_reconstruction(path: Path, sequence: Sequence, result: Reconstruction) -> None:
    """The trial's sequence in sequence-file keys plus rec_points3d, rec_R, rec_t and
    rec_images (the model images, scoring.model_images, NaN where not reconstructed)."""
    arrays = {"tracks": sequence.tracks, "name": np.array(sequence.name),
              "rec_points3d": result.points}
    images = scoring.model_images(sequence, result)
    if images is not None:
        arrays["rec_images"] = images
    if sequence.K is not None:
        arrays["K"] = np.asarray(sequence.K)
    if sequence.image_size is not None:
        arrays["image_size"] = np.array(sequence.image_size)
    tr = sequence.truth
    if tr is not None:
        for key, val in (("points3d", tr.points), ("R", tr.R), ("t", tr.t),
                         ("tracks_true", tr.images)):
            if val is not None:
                arrays[key] = val
    if result.R is not None:
        arrays["rec_R"] = result.R
    if result.t is not None:
        arrays["rec_t"] = result.t
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)


def resolve_init(method: Method, compose_method, missing: str) -> Method:
    """A method whose `init` names another method (e.g. colmap refine) gets an instance,
    and, unless its `init_missing` is set, the cell's `missing` for that init's tracks."""
    init = getattr(method, "init", None)
    if isinstance(init, str):
        method.init = build(compose_method(init), f"method {init!r} (init)")
    if hasattr(method, "init_missing") and method.init_missing is None:
        method.init_missing = missing
    return method


def cell_template(cfg: DictConfig, method_label: str, dataset_label: str, first: Sequence,
                  stochastic: bool, timeout: float | None, **extra) -> dict:
    """The fields every record of a cell shares (its identity included), from the cell's
    config and its first sequence; `extra`: more run_params (they enter the identity)."""
    template = dict(method=method_label, dataset=dataset_label, seed=cfg.seed,
                    method_params=params_of(cfg.method), dataset_params=params_of(cfg.dataset))
    run_params = {"method._target_": cfg.method.get("_target_"),
                  "dataset._target_": cfg.dataset.get("_target_"), "missing": cfg.missing,
                  "ml_bound": bool(cfg.ml_bound), "timeout": timeout,
                  # generated data follows from the config; other data is digested
                  "data": None if stochastic else sequence_digest(first), **extra}
    if "category" in first.meta:  # e.g. Hopkins 155's: the reports group by it
        run_params["category"] = first.meta["category"]
    template.update(identity(template["method_params"], template["dataset_params"],
                             cfg.seed, run_params))
    return template


def run_cell(cfg: DictConfig, method_label: str, dataset_label: str, results: ResultsFile,
             out_dir: Path, compose_method, cache: SuiteCache | None = None) -> list[Record]:
    """All trials of one cell, appended to `results` as they finish; `cache`: what the
    suite's earlier cells built and, for the same dataset config, made (bench.cache).

    Raises HarnessError (exit status 2) when the method or dataset cannot be built or the
    first sequence is invalid: nothing is written then."""
    # read once, not per trial (10 us a lookup)
    missing, save, reference = cfg.missing, cfg.save, bool(cfg.reference)
    if missing not in MISSING_CHOICES:
        raise ConfigError(f"missing={missing!r}; valid: {', '.join(MISSING_CHOICES)}")
    wanted, seed = whole_number(cfg, "trials", 1), whole_number(cfg, "seed", 0)
    timeout = guard.check_timeout(cfg.timeout)
    built = None if cache is None else cache.objects
    dataset = build_once(cfg.dataset, f"dataset {dataset_label!r}", built)
    # resolve_init gives the method the cell's `missing`: one object per value of it
    method = resolve_init(build_once(cfg.method, f"method {method_label!r}", built,
                                     missing), compose_method, missing)
    if not isinstance(method, Method):
        raise ConfigError(f"method {method_label!r}: {type(method).__name__} is not a "
                          "bench.types.Method")
    bound = None
    if cfg.ml_bound:
        from methods.colmap import Colmap

        bound = Colmap(mode="bound")
    stochastic = getattr(dataset, "stochastic", True)
    trials = wanted if stochastic else 1
    subset = trial_subset(cfg, trials)
    def sequence(k: int) -> Sequence:
        make = partial(dataset.sequence, trial_rng(seed, k))
        return make() if cache is None else cache.sequence(dataset, seed, k, make)

    if missing == "complete":
        import methods.completion  # noqa: F401 - imported here, not in a trial's preparation
    made = time.perf_counter()
    first = sequence(0)  # bad data fails here, before any output
    made = time.perf_counter() - made  # counted in trial 0's prepare_seconds
    template = cell_template(cfg, method_label, dataset_label, first, stochastic, timeout)
    done = results.done(Record(**template, trial=0), resume=bool(cfg.resume))
    todo = [k for k in subset if k not in done]
    records = []
    bar = tqdm(total=len(todo), desc=f"{method_label} on {dataset_label}", unit="trial",
               delay=2.0, disable=not cfg.progress, leave=False)
    for k in todo:
        started = time.perf_counter() - (made if k == 0 else 0.0)
        try:
            seq = first if k == 0 else sequence(k)
        except HarnessError as exc:
            record, result = Record(**template, trial=k, status="failed",
                                    error=one_line(exc)), None
        else:
            record, result = run_trial(method, seq, dict(template, trial=k), missing,
                                       bound, timeout, reference=reference, cache=cache,
                                       started=started)
            if save and result is not None:
                folder = out_dir / "reconstructions"
                folder.mkdir(exist_ok=True)
                name = reconstruction_file(dataset_label, method_label, k,
                                           template["config_digest"])
                save_reconstruction(folder / name, seq, result)
        results.append(record)
        records.append(record)
        bar.update()
    bar.close()
    results.sync()
    return records
