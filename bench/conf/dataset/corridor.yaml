# Oxford VGG Corridor (synthetic), 11 views x 737 points (50% observed), from the projective bundle adjustment datasets
# (Hong et al., ECCV 2016) under ${data_root}/vgg-pba/Corridor: tracks M, mask W and the
# noise-free true images M_true (truth_px); no cameras, no 3-D points (shape_rms is NaN).
# The principal point is assumed at the centre of image_size (not given by the data).
# f: assumed focal length, px (not given). 800: the lowest noise-free reprojection of COLMAP's
# mapper on M_true over f in 300..1500 (loosely determined: 0.18 px at 800, 0.19 at 1000, 0.22 at 600).
# image_size: 512 x 512, assumed: the coordinates stay inside it (the images are not in the data).
# null f: only the principal point; the methods that need K skip.
# frames, complete, min_views: as in house.yaml.
_target_: datasets.pba.PbaScene
label: corridor
root: ${data_root}
folder: vgg-pba/Corridor
file: corridor.mat
image_size: [512, 512]
f: 800
frames: null
complete: false
min_views: 2
