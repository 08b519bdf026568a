# Test renders of the motions and streets of issues 22 and 23: each case is a scenario preset (base) with
# section overrides, rendered under its own name (benchmarks/render_motion_cases.py; its scene seed is drawn
# from the case name). Keys: pipelines/synth/config.py (TrajectoryConfig, SceneConfig).
pan_in_place:          # a camera turning about its optical centre: yaw 0.5-2 deg/frame, pitch, no translation
  base: open_road
  trajectory: {source: procedural, motion: pan_in_place, pan_yaw_rate_deg: [1.0, 1.5], pan_pitch_deg: [2.0, 3.0]}
stop_and_go:           # brake to a standstill at a junction, stand 2.5-3 s while cars cross ahead, pull away
  base: open_road
  trajectory:
    source: procedural
    motion: stop_and_go
    stop_speed: [5.0, 7.0]
    stop_decel: [2.0, 2.5]
    stop_time: [2.5, 3.0]
    pull_away_accel: [1.5, 2.0]
  scene: {crossing_cars_per_stop: 3.0, lanes_left: 1}
creep:                 # a queue: creeping at 0.2-2 m/s with stops
  base: open_road
  trajectory: {source: procedural, motion: creep, creep_speed: [0.8, 2.0], stop_time: [1.0, 2.0], cruise_time: [1.0, 2.5]}
  scene: {parked_cars_per_100m: 6.0, lanes_left: 1}
junction_turn:         # stand, pull away, 80-95 deg over a 6-10 m radius at 2-5 m/s
  base: open_road
  trajectory: {source: procedural, motion: junction_turn, stop_time: [1.5, 2.0], turn_speed: [3.0, 4.0]}
  scene: {lanes_left: 1, crossing_cars_per_stop: 2.0}
crest:                 # an on-ramp into a crest: grade 0 -> 5 % over 60 m, then over the top to -4 %, banked +-3 deg
  base: open_road
  trajectory:
    source: procedural
    speed_min: 10.0
    speed_max: 12.0
    curvature_max: 0.002
    turn_rate: 0.0
    grade_profile: [[0.0, 0.0], [10.0, 0.0], [70.0, 0.05], [90.0, 0.05], [150.0, -0.04]]
    bank_profile: [[0.0, 0.0], [20.0, 3.0], [80.0, 3.0], [130.0, -3.0]]
  scene: {tile_step: 2.0}   # the ground's triangles follow the vertical curve to ~1 mm
narrow_parked_street:  # one lane each way, cars parked bumper to bumper on both sides, 15 cm kerbs up to
  base: open_road      # raised pavements, dark low-texture asphalt (the renderer casts no shadows)
  trajectory: {source: procedural, speed_min: 6.0, speed_max: 9.0, curvature_max: 0.004}
  scene:
    lane_width: 3.0
    lanes_left: 1
    shoulder: 2.4                     # a parking strip on each side, the kerb beyond it
    parked_cars_per_100m: 14.0
    parked_car_sides: 2
    parked_car_row: [3, 6]
    parked_car_offset: [1.0, 1.3]
    kerb_height: 0.15
    buildings_per_100m: 6.0
    building_setback: [0.5, 3.0]
    building_height: [8.0, 18.0]
    trees_per_100m: 4.0
    tree_setback: [0.5, 2.0]
    low_walls_per_100m: 2.0
    hedges_per_100m: 1.0
    asphalt_albedo: 0.16
    asphalt_contrast: 0.5
    cars_oncoming_per_km: 15.0
    cars_same_per_km: 0.0
    car_speed: [6.0, 10.0]
handheld:              # a camera carried by hand along a park path: the real motion of TUM RGB-D fr1/xyz
  base: park           # (../shared/data/trajectories), 1 cm and 0.5 deg a frame at 30 Hz, its gravity unknown
  camera: {fps: 30.0}
  trajectory: {source: tum, tum_start: 0.0}
