# open_road: rural road / highway, 8-25 m/s, sparse roadside structure, much of the image far away,
# oncoming and overtaking traffic. Every number the renderer uses can be set here (see
# pipelines/synth/config.py for all keys and their defaults).
camera:
  fx: 718.856
  fy: 718.856
  cx: 607.1928
  cy: 185.2157
  width: 1241
  height: 376
  downscale: 2.0
  height_m: 1.65
  fps: 10.0
  supersample: 1
  msaa: 1
trajectory:
  source: mixed          # kitti | procedural | mixed
  speed_min: 8.0
  speed_max: 25.0
  curvature_max: 0.004
  turn_rate: 0.0005
  turn_curvature: 0.01
scene:
  ground_macro: 0.7      # 23 m variation layer over the ground materials (wear, soil, patchy grass)
  object_macro: 0.8      # the same layer on every static object, from a random place: no two alike
  layout: road
  tile_step: 8.0          # m; the ground follows the gently graded path, coarse triangles suffice
  lane_width: 3.5
  lanes_left: 2          # overtaking lane + oncoming lane
  lanes_right: 0
  shoulder: 2.5
  buildings_per_100m: 1.0
  building_setback: [6.0, 35.0]
  trees_per_100m: 9.0
  tree_setback: [1.5, 25.0]
  poles_per_100m: 4.0
  signs_per_100m: 2.0
  parked_cars_per_100m: 0.3
  walls_per_100m: 0.3
  delineators_per_100m: 5.0   # marker posts at the verge edge
  fences_per_100m: 2.0
  fence_setback: [0.5, 6.0]
  far_features_per_100m: 4.0
  cars_oncoming_per_km: 20.0   # a busy two-lane road: moving cars hold ~8 % of the matches (14 + 8: ~1.4 %)
  cars_same_per_km: 12.0
  car_speed: [12.0, 28.0]
photometry:
  lighting: day
  exposure: 1.6          # exposed for the scene, not the sky: the sky saturates as in KITTI, ~1.5 % of
  sky: 0.7               # geometry clips (KITTI: 4 % of all pixels), the median lands near KITTI's
  sun_elevation_deg: 40.0
  gamma: 1.0
  noise_read: 0.7
  noise_shot: 0.02
  psf_sigma: 0.5
