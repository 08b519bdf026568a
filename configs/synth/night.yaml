# night: the road layout at night - headlight cones falling off with distance, street lamps,
# oncoming headlights as bright moving blobs, sensor gain noise, motion blur, low contrast,
# crushed shadows.
# Its photometry: section also lights every paired night (synthesize --scenario open_road --night-route:
# scenario open_road_night, the open_road sequences' routes, layouts and traffic under this lighting, plus
# street lamps every lamp_spacing m); its camera, trajectory and scene sections are not used there.
camera:
  ground_aniso: 3         # taps of the ground's anisotropic filtering (4 by day): dark ground shows less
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
  speed_min: 6.0
  speed_max: 15.0
  curvature_max: 0.008
  turn_rate: 0.002
  turn_curvature: 0.03
scene:
  view_radius: 250.0      # m; beyond the lamps and headlights the night hides what lies farther
  ground_macro: 0.7      # 23 m variation layer over the ground materials (wear, soil, patchy grass)
  object_macro: 0.8      # the same layer on every static object, from a random place: no two alike
  layout: road
  tile_step: 8.0          # m; the ground follows the gently graded path, coarse triangles suffice
  lane_width: 3.5
  lanes_left: 2
  lanes_right: 1         # parking lane
  shoulder: 3.0
  buildings_per_100m: 2.0
  building_setback: [3.0, 20.0]
  trees_per_100m: 5.0
  poles_per_100m: 1.0
  signs_per_100m: 0.8
  parked_cars_per_100m: 2.0
  parked_car_offset: [-1.4, -1.1]   # in the parking lane, at the kerb (pedestrians walk on the shoulder)
  walls_per_100m: 1.0
  delineators_per_100m: 3.0
  fences_per_100m: 1.0
  far_features_per_100m: 1.0
  cars_oncoming_per_km: 18.0
  cars_same_per_km: 8.0
  car_speed: [8.0, 16.0]
  pedestrians_per_km: 6.0
photometry:
  lighting: night
  ambient: 0.015
  sky: 0.02
  haze_distance: 2000.0
  gamma: 1.6
  exposure: 1.0
  gain: 4.0
  noise_read: 1.2
  noise_shot: 0.08
  psf_sigma: 0.5
  black_level: 0.03
  contrast: 0.8
  motion_blur: 0.5
  headlight: 90.0
  headlight_cone_deg: 24.0
  lamp: 60.0
  lamp_spacing: 35.0
  lamp_height: 6.0
  max_lamps: 8            # the nearest 8 lamps light a frame (~0.8 ms each); farther pools fade out
  bloom: 0.5
  # Per-sequence lighting "from dusk to deep night" (off here: the demo keeps its fixed lighting; a corpus
  # recipe turns it on with load_preset("night", overrides={"photometry": {"dusk_range": [0.0, 1.0]}})).
  # Each sequence draws a dusk level u uniformly in dusk_range (within [0, 1]) from its scene seed; u = 0 is
  # the ambient, sky and gain above (deep night), u = 1 the dusk_* values (ambient and sky rise, the gain
  # falls, log-linearly in u). scene.json records the drawn level and values under "lighting".
  # dusk_range: [0.0, 1.0]
  # dusk_ambient: 0.15    # civil dusk on a road (the defaults)
  # dusk_sky: 0.3
  # dusk_gain: 1.5
