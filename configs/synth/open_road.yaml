# open_road: rural road / highway, 8-25 m/s, sparse roadside structure, much of the image far away,
# oncoming and overtaking traffic. Every number the renderer uses can be set here (see
# pipelines/synth/config.py for all keys and their defaults). Its paired night (--night-route, scenario
# open_road_night) keeps the camera, trajectory and scene sections below and takes night.yaml's photometry.
camera:
  fx: 718.856
  fy: 718.856
  cx: 607.1928
  cy: 185.2157
  width: 1241
  height: 376
  downscale: 2.0
  height_m: 1.65          # the fixed mount, used where height_m_range is not given
  height_m_range: [1.2, 2.0]        # each sequence draws its camera mount from its seed: height (m),
  mount_pitch_deg_range: [-3.0, 3.0]  # pitch and roll on the vehicle body (degrees), recorded in
  mount_roll_deg_range: [-2.0, 2.0]   # scene.json's camera_mount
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
  walls_per_100m: 0.3
  # close to the road, as on a suburban street (KITTI 06): parked cars on the shoulder, a kerb up to the
  # verge, low walls, hedges, fences and shrubs a few metres from it - static structure below the horizon
  # that is not the road plane
  parked_cars_per_100m: 3.0   # per side, in rows of 1-4
  parked_car_sides: 2
  parked_car_offset: [1.0, 1.3]   # centre line beyond the road edge: on the shoulder, clear of the kerb
  parked_car_row: [1, 4]
  kerb_height: 0.13
  low_walls_per_100m: 1.5
  hedges_per_100m: 2.0
  roadside_setback: [0.2, 2.5]
  delineators_per_100m: 5.0   # marker posts at the verge edge
  fences_per_100m: 2.0
  fence_setback: [0.3, 3.0]
  bushes_per_100m: 3.0
  bush_setback: [0.3, 3.0]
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
