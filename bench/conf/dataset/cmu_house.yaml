# CMU VASC "house" motion sequence, point-view matrix by Rahul Raguram, under
# ${data_root}/cmu-house: 101 frames x 215 points, all seen in every frame. No cameras, no
# truth, no intrinsics: scored by fit_px (the long real sequence).
# image_size: assumed (the images are not in the data): the coordinates stay inside
# 512 x 480 (x 100-489, y 41-474); the principal point is its centre.
# f: an assumed focal length, px, for the methods that need K (null: they skip).
_target_: datasets.cmu.CmuHouse
root: ${data_root}
folder: cmu-house
file: PointViewMatrix.txt
image_size: [512, 480]
f: null
frames: null
complete: false
min_views: 2
