# Middlebury dinoRing (Seitz et al., CVPR 2006): tracks made from its 48 images (640 x 480) under
# ${data_root}/middlebury-dino-ring, scored against dinoR_par.txt (K, R, t per image: Euclidean).
# The tracking keys are those of dataset=images (datasets.images); the images need
# `python -m datasets fetch dino_ring --images`. See datasets.imagescenes.
# By default frames 18-40: where the untextured dinosaur gives SIFT enough to link.
_target_: datasets.imagescenes.SceneImages
root: ${data_root}
scene: dinoring_images
matching: sequential
overlap: 3
min_views: 3
max_px: 1.0
max_features: 8192
seed: 0
frames: default  # the scene's own frames (datasets.imagescenes.SCENES); null: all
cache: null
progress: ${progress}
