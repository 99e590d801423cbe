# How the control rate moves the wheel-hop peak: the discretized rig (the live rig's floats)
# at five control periods over the wheel-hop band, skyhook on-off, paper delay model.
name: control_rate_wheel_hop
axes:
  law: [skyhook_on_off]
  delay_model: [paper]
  tau_s: [0.01]
  period_s: [0.0005, 0.001, 0.002, 0.005, 0.01]
  freq_hz: {start: 6.0, stop: 16.0, num: 21}
compute: [replica]
settings:
  replica_duration_s: 12.0
  replica_measure_s: 4.0
  chunk_points: 7
plots:
  - {kind: curve, name: wheel_hop_transmissibility, x: freq_hz, value: replica_body_transmissibility_h1,
     series: period_s}
  - {kind: curve, name: wheel_hop_tyre_load, x: freq_hz, value: replica_dynamic_tyre_load_rms_ratio,
     series: period_s}
