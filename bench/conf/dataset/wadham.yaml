# Oxford VGG Wadham College, 5 views x 1331 points (45% observed), from the projective bundle adjustment datasets
# (Hong et al., ECCV 2016) under ${data_root}/vgg-pba/Wadham: tracks M, mask W and the
# noise-free true images M_true (truth_px); no cameras, no 3-D points (shape_rms is NaN).
# The principal point is assumed at the centre of image_size (not given by the data).
# f: assumed focal length, px (not given). 1100: Merton College I's own VGG cameras give 1094-1132 px
# on the same 1024 x 768 images, and a perspective fit of Wadham's M_true is best at 1100 of 900..1300.
# image_size: 1024 x 768, as Merton College I's images; the observed coordinates lie inside it.
# null f: only the principal point; the methods that need K skip.
# frames, complete, min_views: as in house.yaml.
_target_: datasets.pba.PbaScene
label: wadham
root: ${data_root}
folder: vgg-pba/Wadham
file: wadham.mat
image_size: [1024, 768]
f: 1100
frames: null
complete: false
min_views: 2
