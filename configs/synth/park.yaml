# park: a closed campus, 2-6 m/s, narrow paths, tight turns, dense close structure and
# vegetation, pedestrians and cyclists.
camera:
  downscale: 2.0
  height_m: 1.65          # the fixed mount, used where height_m_range is not given
  height_m_range: [1.2, 2.0]        # each sequence draws its camera mount from its seed: height (m),
  mount_pitch_deg_range: [-3.0, 3.0]  # pitch and roll on the vehicle body (degrees), recorded in
  mount_roll_deg_range: [-2.0, 2.0]   # scene.json's camera_mount
  fps: 10.0
  supersample: 1
  msaa: 1
trajectory:
  source: mixed
  speed_min: 2.0
  speed_max: 6.0
  min_kitti_speed: 2.0
  curvature_max: 0.03
  curvature_length: 25.0
  turn_rate: 0.02
  turn_curvature: 0.1
scene:
  ground_macro: 0.7      # 23 m variation layer over the ground materials (wear, soil, patchy grass)
  object_macro: 0.8      # the same layer on every static object, from a random place: no two alike
  layout: park
  lane_width: 5.0        # the path
  lanes_left: 0
  lanes_right: 0
  shoulder: 0.6          # gravel edging
  ground_extent: 120.0
  view_radius: 200.0
  buildings_per_100m: 3.0
  building_setback: [4.0, 20.0]
  building_size: [8.0, 20.0]
  building_height: [4.0, 10.0]
  trees_per_100m: 16.0
  tree_setback: [0.5, 20.0]
  tree_height: [4.0, 10.0]
  poles_per_100m: 3.0
  signs_per_100m: 1.5
  parked_cars_per_100m: 0.0
  walls_per_100m: 4.0
  hedges_per_100m: 2.0     # hedges, low walls and shrubs right beside the path
  low_walls_per_100m: 1.0
  roadside_setback: [0.2, 2.0]
  bushes_per_100m: 3.0
  bush_setback: [0.2, 2.5]
  fences_per_100m: 1.5
  fence_setback: [0.5, 6.0]
  far_features_per_100m: 1.0
  far_distance: [60.0, 110.0]
  cars_oncoming_per_km: 0.0
  cars_same_per_km: 0.0
  pedestrians_per_km: 60.0
  cyclists_per_km: 15.0
photometry:
  lighting: day
  exposure: 1.6          # exposed for the scene, not the sky: the sky saturates as in KITTI, ~1.5 % of
  sky: 0.7               # geometry clips (KITTI: 4 % of all pixels), the median lands near KITTI's
  sun_elevation_deg: 55.0
  gamma: 1.0
  noise_read: 0.7
  noise_shot: 0.02
  psf_sigma: 0.5
