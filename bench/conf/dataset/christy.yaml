# Christy & Horaud (1996) Sect. 7. Parameters: datasets.synthetic.Christy.
# D = centroid distance / point-set diameter (middle of the path; mean for `toward`).
_target_: datasets.synthetic.Christy
frames: 15
points: 42
noise: 1.0
f: 1000.0             # alpha_u = alpha_v
image_size: [512, 512]  # u_c = v_c = 256
radius: 1.0
D: 5.0
motion: parallel      # parallel | toward
offset: [0.05, 0.05]  # centroid off the optical axis, in diameters
lateral_travel: 0.2   # parallel: total translation along x, in diameters
depth_travel: 0.5     # toward: total decrease of the distance, in diameters
step: 2.0             # degrees of rotation between views
axis: [1.0, 1.0, 0.0]
scene_seed: null
