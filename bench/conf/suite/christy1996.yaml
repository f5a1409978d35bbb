# Christy and Horaud (1996), Sect. 7 and Figs. 2-5: paraperspective factorization against
# the iterative paraperspective and weak perspective algorithms, 15 views, 42 points,
# sigma = 1 px, relative distance D, motion parallel to the image plane or toward the camera.
name: christy1996
paper: christy1996
trials: 100
blocks:
  - methods: [para, affine_iterative]
    datasets: [christy]
    sweep:
      dataset.D: [3, 4, 5, 7, 10]
      dataset.motion: [parallel, toward]
  - methods: [affine_iterative]
    datasets: [christy]
    overrides: [method.base=weak]
    sweep:
      dataset.D: [3, 4, 5, 7, 10]
      dataset.motion: [parallel, toward]
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
