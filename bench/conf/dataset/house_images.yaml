# Oxford VGG Model House: tracks made from its 10 images (768 x 576) under ${data_root}/model-house/images,
# scored against the VGG cameras house.00N.P (Euclidean: K, R, t and the points triangulated with them).
# The tracking keys are those of dataset=images (datasets.images); the images need
# `python -m datasets fetch house --images`. See datasets.imagescenes.
_target_: datasets.imagescenes.SceneImages
root: ${data_root}
scene: house_images
matching: sequential
overlap: 3
min_views: 3
max_px: 1.0
max_features: 8192
seed: 0
frames: default  # the scene's own frames (datasets.imagescenes.SCENES); null: all
cache: null
progress: ${progress}
