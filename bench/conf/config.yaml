# Defaults of `python -m bench`. Every key can be overridden on the command line.
defaults:
  - _self_
  - method: symmetric
  - dataset: approach
  - suite: null
  - override hydra/job_logging: stdout

trials: 20          # seeded trials per cell (a dataset that is not stochastic runs once)
seed: 0             # trial k draws from numpy SeedSequence([seed, k])
only_trials: null   # a list of trial indices, e.g. [3,17]: run only those of the trials
save: false         # also write reconstructions/<dataset>-<method>-<trial>.npz
missing: block      # incomplete tracks for methods that need complete ones:
                    #   block (the complete sub-block), complete (affine completion), skip
ml_bound: false     # add ml_ratio: shape_rms over the COLMAP bound on the same trial
timeout: null       # seconds per reconstruct call (null: no limit)
reference: true     # time a fixed reference computation after each trial (ref_seconds, what
                    #   the nightly's speed check divides by); false: leave it out
resume: false       # with the same output folder: compute only what is missing
progress: true      # progress bar on runs longer than a couple of seconds
data_root: ${oc.env:BENCH_DATA_ROOT,null}  # recorded data; null: the per-user cache that
                    #   `python -m datasets fetch NAME` fills (~/.cache/affine-bench)
max_file_bytes: null  # a sequence file's arrays may take at most this (e.g. 2G; null: env
                      #   BENCH_MAX_FILE_BYTES, else 1/6 of the available memory)
out_root: outputs
history: ${out_root}/history.sqlite  # the history store (SQLite) that runs are recorded in
record: false       # true: record this run in the history too (the nightly always is)

hydra:
  callbacks:
    combine_report:         # one table and one report for a whole multirun
      _target_: bench.callbacks.CombineReport
  output_subdir: null
  job:
    chdir: false
  run:
    dir: ${out_root}/runs/${now:%Y-%m-%d_%H-%M-%S}_${run_name:${hydra:runtime.choices.method},${hydra:runtime.choices.dataset},${hydra:runtime.choices.suite}}
  sweep:
    dir: ${out_root}/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${run_name:${hydra:runtime.choices.method},${hydra:runtime.choices.dataset},${hydra:runtime.choices.suite}}
