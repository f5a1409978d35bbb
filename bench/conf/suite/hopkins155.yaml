# Hopkins 155 (Tron and Vidal, CVPR 2007): every method on every motion group of every
# sequence (the *_g12-style sub-sequences, which repeat groups, left out), scored by fit_px.
# Without an assumed focal length (dataset.f) the methods that need K (para,
# affine_iterative, colmap) skip, saying so. Writes hopkins155.md / .csv: the median fit_px
# per category (checkerboard, traffic, articulated) and method.
name: hopkins155
paper: hopkins155
trials: 1
blocks:
  - methods: [orthographic, weak, para, symmetric, affine_iterative, colmap]
    datasets: [hopkins]
    recorded: true
    sweep:   # the sequences with 2 motion groups
      dataset.sequence: [arm, cars1, cars2, cars4, cars6, cars7, cars8, head, kanatani1, kanatani2,
                        kanatani3, people1, people2, truck1, truck2]
      dataset.body: [0, 1]
  - methods: [orthographic, weak, para, symmetric, affine_iterative, colmap]
    datasets: [hopkins]
    recorded: true
    sweep:   # the sequences with 3 motion groups
      dataset.sequence: [1R2RC, 1R2RCR, 1R2RCT_A, 1R2RCT_B, 1R2TCR, 1R2TCRT, 1RT2RCR, 1RT2RCRT,
                        1RT2RTCRT_A, 1RT2RTCRT_B, 1RT2TC, 1RT2TCRT_A, 1RT2TCRT_B, 2R3RTC, 2R3RTCRT,
                        2RT3RC, 2RT3RCR, 2RT3RCT_A, 2RT3RCT_B, 2RT3RTCRT, 2T3RCR, 2T3RCRT, 2T3RCRTP,
                        2T3RCTP, 2T3RTCR, articulated, cars10, cars2B, cars2_06, cars2_07, cars3, cars5,
                        cars9, three-cars, two_cranes]
      dataset.body: [0, 1, 2]
  - methods: [orthographic, weak, para, symmetric, affine_iterative, colmap]
    datasets: [hopkins]
    recorded: true
    sweep:   # the sequences with 5 motion groups
      dataset.sequence: [dancing]
      dataset.body: [0, 1, 2, 3, 4]
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
