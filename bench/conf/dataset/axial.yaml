# The object comes toward the camera along the optical axis while turning
# (Kanatani et al. Eq. 41 carries no information). Parameters: datasets.synthetic.Axial.
_target_: datasets.synthetic.Axial
frames: 11
points: 50
noise: 1.0
f: 600.0
image_size: [600, 600]
radius: 1.0
start_distance: 15.0
end_distance: 8.0
rotation: [30.0, 40.0, 20.0]
scene_seed: null
