# Kanatani, Sugaya and Ackermann (2007), Sect. 6 and Fig. 5: weak perspective,
# paraperspective at an assumed focal length f, and the symmetric affine camera on four
# generated sequences (600 x 600, f = 600 px, 11 frames, sigma = 1 px).
name: kanatani2007
paper: kanatani2007
trials: 100
blocks:
  - methods: [weak, symmetric]
    datasets: [approach, lateral, orbit, deep]
  - methods: [para]
    datasets: [approach, lateral, orbit, deep]
    sweep:
      method.f: [300, 450, 600, 900, 1200, 2400]
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
