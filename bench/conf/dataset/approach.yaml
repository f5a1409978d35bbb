# The default: the object comes toward the camera off the optical axis while turning.
# Parameters: datasets.synthetic.Approach. Lengths in world units (object radius 1).
_target_: datasets.synthetic.Approach
frames: 11
points: 50
noise: 1.0            # px, Gaussian on x and y
f: 600.0              # px
image_size: [600, 600]
radius: 1.0
start_distance: 15.0
end_distance: 8.0
start_offset: [-1.5, 0.8]
end_offset: [0.6, 0.5]
rotation: [30.0, 40.0, 20.0]   # degrees about x, y, z over the sequence
scene_seed: null      # int: the same object in every trial; null: a new one per trial
