# COLMAP (pycolmap 4.x): the perspective maximum-likelihood reference.
# mode: mapper (incremental mapper on the tracks) | refine (bundle adjustment from `init`)
#       | bound (bundle adjustment from the truth; generated sequences only)
_target_: methods.colmap.Colmap
mode: mapper
pairs: all          # frame pairs matched: all, or a window w (b - a <= w)
verify: true        # COLMAP's RANSAC two-view verification; false: matches written as inliers
init: null          # refine: a method name, e.g. affine_iterative (resolved by the runner)
seed: 0
min_inliers: 15     # the mapper's inlier minima (COLMAP's defaults are for SIFT-sized sets)
max_iterations: 200
tolerance: 1.0e-12  # Ceres function / gradient / parameter tolerance
