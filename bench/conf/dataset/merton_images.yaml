# Oxford VGG Merton College I: tracks made from its 3 images under ${data_root}/merton-college-1/images,
# scored against the VGG cameras 2D/00N.P (Euclidean).
# The tracking keys are those of dataset=images (datasets.images); the images need
# `python -m datasets fetch merton --images`. See datasets.imagescenes.
_target_: datasets.imagescenes.SceneImages
root: ${data_root}
scene: merton_images
matching: sequential
overlap: 3
min_views: 3
max_px: 1.0
max_features: 8192
seed: 0
frames: default  # the scene's own frames (datasets.imagescenes.SCENES); null: all
cache: null
progress: ${progress}
