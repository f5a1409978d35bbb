# One point of the map's grid (suite=map): a motion family at a perspective strength,
# off-axis position, noise and share of missing entries. Parameters: datasets.synthetic.Grid.
_target_: datasets.synthetic.Grid
frames: 11
points: 50
noise: 1.0            # px, Gaussian on x and y
image_size: [600, 600]
radius: 1.0
scene_seed: null
motion: approach      # approach | lateral | orbit
depth_ratio: 4.0      # closest centroid depth over the object's size (its diameter)
offset: 0.3           # the centroid's image off the principal point, in image half-widths
drift: 0.8            # approach, lateral: its image moves this far (half-widths) across
missing: 0.0          # share of entries missing (tracks that start late or end early)
image_radius: 0.2     # the object's image radius at the closest frame, in half-widths
f: null               # px; null: 2 * image_radius * half-width * depth_ratio (same image size)
rotation: [30.0, 40.0, 20.0]   # approach, lateral: degrees about x, y, z over the sequence
arc: 60.0             # orbit: degrees swept
elevation: 20.0       # orbit: degrees
model: perspective    # perspective, or the exact orthographic | weak | para images
