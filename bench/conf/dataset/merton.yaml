# Oxford VGG Merton College I (3 frames, 717 tracks; 241 seen in all three)
# under ${data_root}/merton-college-1. Parameters as in house.yaml.
_target_: datasets.recorded.Merton
root: ${data_root}
folder: merton-college-1
frames: null
complete: false
min_views: 2
image_size: [1024, 768]  # px, as its images 00N.jpg
