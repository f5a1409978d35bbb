# Hopkins 155 (Tron and Vidal, CVPR 2007) under ${data_root}/hopkins155: one motion group
# (body, 0-based) of one sequence (a folder name; the *_g12-style sub-sequences are refused:
# they repeat groups of their parent). Complete tracks, no 3-D truth: scored by fit_px.
# The principal point is the image centre; the focal length is unknown: f (px) is an
# assumed one for the methods that need K (null: they skip, saying so).
_target_: datasets.hopkins.Hopkins
root: ${data_root}
sequence: 1R2RC
body: 0
f: null
frames: null
complete: false
min_views: 2
