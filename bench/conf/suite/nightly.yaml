# The nightly regression matrix: every method on the generated sequences with enough trials
# to be stable, COLMAP on two of them, and a small block of the recorded sequences (3-D,
# image and pixel truth) from the data root. Compared trial by trial with
# reports/nightly/baselines/nightly.csv (regression.csv and regression.md in the run folder; exit 1
# on a regression or a baseline cell that did not run) and recorded in the history store.
# Rewrite the baseline on purpose with:
#   python -m bench suite=nightly suite.update_baseline=true
name: nightly
trials: 40
baseline: nightly.csv
update_baseline: false
accuracy_relative: 0.01   # regressed: the mean paired change exceeds 1% of the baseline
accuracy_floor: 0.0001    # mean plus this (units of the metric), and is significant
speed_threshold: 0.3      # regressed: a method's time ratio grew beyond 1.3x its baseline
speed_threshold_long: 0.3 # ... for methods with trials of milliseconds (time ratio >= 10): the
                          # same 1.3x here (docs/nightly.md); raise it where long trials drift
history: ${history}       # every nightly is recorded in the history store; on a machine
                          # other than the baseline's, speed is judged against the median
                          # of the last 5 nightlies of this machine there
recorded: true            # false: leave the recorded blocks out (judge the generated cells)
allow_missing: []         # cells that may be absent: a method, a dataset or
                          # "METHOD on DATASET" (wildcards * and ?); any other baseline
                          # cell that did not run fails the check
bisect: false             # true: on a regression, bisect the commits since the last good run
blocks:
  - methods: [orthographic, weak, para, symmetric, affine_iterative]
    datasets: [approach, lateral, orbit, axial, deep, christy]
  - methods: [affine_iterative]
    datasets: [christy]
    overrides: [method.base=weak]
  - methods: [colmap]
    datasets: [approach, christy]
    trials: 10
  - methods: [orthographic, weak, para, symmetric, affine_iterative, colmap]
    datasets: [house, merton]
    recorded: true
  - methods: [orthographic, weak, para, symmetric, affine_iterative]
    datasets: [house]
    overrides: [dataset.frames=null, dataset.complete=false, missing=complete]
    recorded: true
  - methods: [orthographic, para]
    datasets: [dino]
    overrides: [missing=complete]
    recorded: true
  - methods: [weak, colmap]
    datasets: [wadham]
    overrides: [missing=complete]
    recorded: true
  - methods: [weak, symmetric]
    datasets: [hopkins, cmu_house]
    recorded: true
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
