# Middlebury templeRing (Seitz et al., CVPR 2006): tracks made from its 47 images (640 x 480) under
# ${data_root}/middlebury-temple-ring, scored against templeR_par.txt (K, R, t per image: Euclidean).
# By default frames 12-30: the longest run of evenly spaced views (19, 7.7 degrees apart); the
# whole ring (frames=null) has gaps of up to 107 degrees between files and needs
# matching=exhaustive (1081 pairs).
# The tracking keys are those of dataset=images (datasets.images); the images need
# `python -m datasets fetch temple_ring --images`. See datasets.imagescenes.
_target_: datasets.imagescenes.SceneImages
root: ${data_root}
scene: temple_images
matching: sequential
overlap: 3
min_views: 3
max_px: 1.0
max_features: 8192
seed: 0
frames: default  # the scene's own frames (datasets.imagescenes.SCENES); null: all
cache: null
progress: ${progress}
