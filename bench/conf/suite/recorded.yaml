# The real-data leaderboard: every method on every recorded sequence (Hopkins 155 has its own
# suite, hopkins155), one trial each (they are not stochastic). The affine methods get the
# affine completion where tracks are missing (missing=complete); COLMAP, the reference row,
# takes the partial tracks as they are. Writes recorded.md / .csv: shape_rms_mirror where
# there is 3-D truth, truth_px where there is image truth, fit_px everywhere, and the main
# score as a multiple of COLMAP's. A dataset missing from the data root is left out (logged).
name: recorded
paper: recorded
trials: 1
blocks:
  - methods: [colmap, orthographic, weak, para, symmetric, affine_iterative]
    datasets: [house, merton, dino, wadham, corridor, library, merton2, merton3, cmu_house]
    overrides: [missing=complete]
    recorded: true
  - methods: [colmap, orthographic, weak, para, symmetric, affine_iterative]
    datasets: [house]
    overrides: [dataset.frames=null, dataset.complete=false, missing=complete]
    recorded: true
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
