# Oxford VGG Model House (10 frames, 672 tracks, 42% observed) under ${data_root}/model-house.
# frames: a list of 0-based frame numbers, a range "start-stop" (both included), or null (all).
# complete: keep only the tracks seen in every chosen frame (else those seen in >= min_views).
_target_: datasets.recorded.House
root: ${data_root}
folder: model-house
frames: 0-4
complete: true
min_views: 2
image_size: [768, 576]  # px, as its images house.00N.pgm
