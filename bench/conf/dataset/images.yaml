# Tracks made from a folder of images or a video (datasets.images): SIFT by pycolmap on the
# CPU, verified matches linked into tracks, the observations one projective reconstruction
# explains within max_px kept, the tracks seen in >= min_views frames; cached under `cache`
# (null: BENCH_TRACKS_CACHE, else the per-user cache) by a digest of the bytes and options.
# matching: sequential (each frame with the `overlap` next ones) or exhaustive (every pair).
# A video: every `step`-th frame, at most `max_frames`.
_target_: datasets.images.ImageFolder
path: ???
matching: sequential
overlap: 3
min_views: 3
max_px: 1.0
max_features: 8192
step: 1
max_frames: null
seed: 0
# frames: a folder's frames by number (a list, a range "start-stop" with both ends included, or
# null for all)
frames: null
cache: null
progress: ${progress}
