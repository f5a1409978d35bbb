# The object moves parallel to the image plane while turning.
# Parameters: datasets.synthetic.Lateral.
_target_: datasets.synthetic.Lateral
frames: 11
points: 50
noise: 1.0
f: 600.0
image_size: [600, 600]
radius: 1.0
distance: 10.0
start_offset: [-2.0, -0.5]
end_offset: [2.0, 1.0]
rotation: [30.0, 40.0, 20.0]
scene_seed: null
