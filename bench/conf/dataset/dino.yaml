# Buchanan-Fitzgibbon rotating dinosaur: 72 x 319 measurement matrix (36 frames, 23% observed,
# 0.0 marks a missing entry) under ${data_root}/rotdino, with the 36 VGG Dinosaur cameras
# (cameras: dino_Ps.mat, frame k = P{k+1}; null: no camera, no truth, pixel scores only).
# The 3-D truth triangulates every track with the cameras; K, R, t by RQ as for Model House.
# max_truth_px: keep the tracks whose truth reprojects within this RMS distance over their
# views (2.0 px drops 5 mismatched tracks: 3.7 to 20 px; the other 314 reproject at 0.41 px
# median, 1.8 px at most); null keeps all 319.
_target_: datasets.recorded.Dino
root: ${data_root}
folder: rotdino
file: rotdino.M_inliers.txt
missing: 0.0
cameras: dino_Ps.mat
max_truth_px: 2.0
frames: null
complete: false
min_views: 2
image_size: [720, 576]  # px, as its images images/viff.0NN.ppm
