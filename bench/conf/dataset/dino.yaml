# Buchanan-Fitzgibbon rotating dinosaur: 72 x 319 measurement matrix (36 frames, 23% observed,
# 0.0 marks a missing entry) under ${data_root}/rotdino. No camera, no 3-D truth: pixel scores only.
_target_: datasets.recorded.Dino
root: ${data_root}
folder: rotdino
file: rotdino.M_inliers.txt
missing: 0.0
frames: null
complete: false
min_views: 2
