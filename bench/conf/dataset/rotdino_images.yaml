# Oxford VGG dinosaur: tracks made from its 36 images (720 x 576) under ${data_root}/rotdino/images,
# scored against the 36 projective cameras of dino_Ps.mat: image truth only (truth_px).
# The tracking keys are those of dataset=images (datasets.images); the images need
# `python -m datasets fetch dino --images`. See datasets.imagescenes.
_target_: datasets.imagescenes.SceneImages
root: ${data_root}
scene: rotdino_images
matching: sequential
overlap: 3
min_views: 3
max_px: 1.0
max_features: 8192
seed: 0
frames: default  # the scene's own frames (datasets.imagescenes.SCENES); null: all
cache: null
progress: ${progress}
