# The nightly regression matrix: every method on the generated sequences with enough trials
# to be stable, COLMAP on two of them, and the recorded sequences when the data root is
# there. Compared with reports/baselines/nightly.csv: exit 1 names the regressed cells.
# Rewrite the baseline on purpose with: python -m bench suite=nightly suite.update_baseline=true
name: nightly
trials: 40
baseline: nightly.csv
update_baseline: false
accuracy_tol: 0.005       # shape_rms_mirror (units of the object's RMS radius)
speed_ratio: 3.0          # a method's time / reference time may grow this much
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
  - methods: [orthographic]
    datasets: [dino]
    overrides: [missing=complete]
    recorded: true
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
