# Which law wins on which ISO 8608 road class at which speed: the discretized rig on
# random roads, ISO 2631 weighted body acceleration, stroke and dynamic tyre load.
name: law_road_speed
axes:
  law: [skyhook_on_off, skyhook_continuous, groundhook_on_off]
  delay_model: [paper]
  tau_s: [0.01]
  road: [iso8608]
  road_class: [A, B, C, D]
  speed_mps: [10.0, 20.0, 30.0]
compute: [replica]
settings:
  replica_duration_s: 30.0
  replica_measure_s: 25.0
  chunk_points: 1
plots:
  - {kind: heatmap, name: weighted_accel_class_C, x: speed_mps, y: law, value: replica_weighted_body_accel_rms_mps2,
     where: {road_class: C}}
  - {kind: curve, name: weighted_accel_vs_speed_class_C, x: speed_mps, value: replica_weighted_body_accel_rms_mps2,
     series: law, where: {road_class: C}}
  - {kind: curve, name: tyre_load_vs_speed_class_D, x: speed_mps, value: replica_dynamic_tyre_load_rms_ratio,
     series: law, where: {road_class: D}}
