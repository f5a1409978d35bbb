# The real-data leaderboard: every method on every recorded sequence (Hopkins 155 has its own
# suite, hopkins155), one trial each (they are not stochastic). The affine methods get the
# affine completion where tracks are missing (missing=complete); COLMAP, the reference row,
# takes the partial tracks as they are. Every reconstruction is saved (save=true), and the
# suite ends with the leaderboard (reports.leaderboard.board): each method on its own support and
# on the support common to all the methods that ran, its coverage, completeness and auc, the
# ranks and the performance profiles. A dataset missing from the data root is left out
# (logged).
name: recorded
leaderboard: true
trials: 1
blocks:
  - methods: [colmap, orthographic, weak, para, symmetric, affine_iterative]
    datasets: [house, merton, dino, wadham, corridor, library, merton2, merton3, cmu_house]
    overrides: [missing=complete, save=true]
    recorded: true
  - methods: [colmap, orthographic, weak, para, symmetric, affine_iterative]
    datasets: [house]
    overrides: [dataset.frames=null, dataset.complete=false, missing=complete, save=true]
    recorded: true
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
