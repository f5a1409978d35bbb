# Strong perspective: a wide-angle camera close to a deep object moving in depth.
# Parameters: datasets.synthetic.Deep.
_target_: datasets.synthetic.Deep
frames: 11
points: 50
noise: 1.0
f: 400.0
image_size: [600, 600]
radius: 1.0
start_distance: 5.0
end_distance: 2.5
start_offset: [-0.6, -0.4]
end_offset: [0.4, 0.4]
rotation: [30.0, 40.0, 10.0]
scene_seed: null
