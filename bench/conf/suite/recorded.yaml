# The real-data leaderboard: every method on every recorded sequence (Hopkins 155 has its own
# suite, hopkins155), one trial each (they are not stochastic). The affine methods get the
# affine completion where tracks are missing (missing=complete); COLMAP, the reference row,
# takes the partial tracks as they are. Every reconstruction is saved (save=true), and the
# suite ends with the leaderboard (reports.leaderboard.board): each method on its own support and
# on the support common to all the methods that ran, its coverage, completeness and auc, the
# ranks and the performance profiles. A dataset missing from the data root is left out
# (logged). The image-made sequences are made once and cached (datasets.images).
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
  # tracks made from the images (datasets.imagescenes), beside the curated ones of the same
  # scenes; the images need `python -m datasets fetch house merton dino temple_ring dino_ring
  # --images` (without them these cells are left out)
  - methods: [colmap, orthographic, weak, para, symmetric, affine_iterative]
    datasets: [house_images, merton_images, temple_images, dinoring_images, rotdino_images]
    overrides: [missing=complete, save=true]
    recorded: true
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
