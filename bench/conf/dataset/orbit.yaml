# The camera circles the object at a fixed distance. Parameters: datasets.synthetic.Orbit.
_target_: datasets.synthetic.Orbit
frames: 11
points: 50
noise: 1.0
f: 600.0
image_size: [600, 600]
radius: 1.0
distance: 8.0
arc: 60.0             # degrees swept over the sequence
elevation: 20.0       # degrees
offset: [1.0, 0.5]    # centroid off the optical axis
scene_seed: null
