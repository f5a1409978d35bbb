# COLMAP (pycolmap 4.x): the perspective maximum-likelihood reference.
# mode: mapper (incremental mapper on the tracks) | global (COLMAP's global mapper, GLOMAP)
#       | refine (bundle adjustment from `init`) | bound (bundle adjustment from the truth;
#       generated sequences only)
_target_: methods.colmap.Colmap
mode: mapper
pairs: all          # frame pairs matched: all, or a window w (b - a <= w)
verify: true        # COLMAP's RANSAC two-view verification; false: matches written as inliers
init: null          # refine: a method name, e.g. affine_iterative (resolved by the runner)
init_missing: null  # refine: incomplete tracks for an init that needs complete ones
                    # (block, complete, skip); null: the cell's `missing`
seed: 0
starts: 4           # mapper / global: runs from seeds seed .. seed + starts - 1; the best is kept
min_angle: 0.1      # coverage step: least triangulation angle (degrees) of an added point
cover: triangulate  # added tracks: triangulate (poses held), joint (adjusted with the poses),
                    # none (the mapper's points alone)
min_inliers: 15     # the mapper's inlier minima (COLMAP's defaults are for SIFT-sized sets)
max_iterations: 200
tolerance: 1.0e-12  # Ceres function / gradient / parameter tolerance
