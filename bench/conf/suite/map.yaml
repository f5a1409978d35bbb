# The map: which camera model wins where. Every method, and COLMAP's bound (bundle
# adjustment from the truth: the ML bound that ml_ratio divides by), on the same seeded
# trials at every point of a grid over the generated sequences' parameters (the `grid`
# dataset: motion, perspective strength, off-axis position, noise, missing entries,
# completed by the affine completion for the methods that need complete tracks).
# Writes map.csv (a verdict per grid point and method, reports.map.grid) and map.html.
#   python -m bench suite=map                     the default grid (1008 points)
#   python -m bench suite=map suite.grid=medium   168 points
#   python -m bench suite=map suite.grid=small    8 points, a first look
name: map
map: true              # a map: map.csv and map.html (reports.map.grid) instead of the cell report
trials: 16
looks: [16, 32, 64]  # a grid point with a verdict still open runs on to the next
                     # (bench.looks); null: `trials` trials at every grid point
grid: default      # default | medium | small (grids below)
methods: [orthographic, weak, para, symmetric, affine_iterative]
grids:
  default:
    dataset.motion: [approach, lateral, orbit]
    dataset.depth_ratio: [1.25, 2.5, 5, 10, 20, 40, 80]   # log-spaced: strong to weak
    dataset.offset: [0, 0.1, 0.25, 0.5]
    dataset.noise: [0.1, 0.5, 2, 6]
    dataset.missing: [0, 0.25, 0.5]
  medium:   # 168 points: docs/map.md's grid, for a machine too busy for the default
    dataset.motion: [approach, lateral, orbit]
    dataset.depth_ratio: [1.25, 2.5, 5, 10, 20, 40, 80]
    dataset.offset: [0.1, 0.5]
    dataset.noise: [0.5, 6]
    dataset.missing: [0, 0.5]
  small:
    dataset.motion: [approach, orbit]
    dataset.depth_ratio: [1.25, 80]
    dataset.offset: [0.1]
    dataset.noise: [0.5]
    dataset.missing: [0, 0.25]
blocks:
  - methods: ${suite.methods}
    datasets: [grid]
    overrides: [missing=complete, reference=false]  # accuracy only: no ref_seconds
    grid: true        # swept: the grid that suite.grid names
  - methods: [colmap]
    datasets: [grid]
    overrides: [missing=complete, method.mode=bound, reference=false]
    grid: true        # swept: the grid that suite.grid names
shards: 1           # with -m suite.shard=0,...,shards-1: the cells split over jobs
shard: null
