# Dense transmissibility curves: the delayed numerics (the paper's 300 s protocol and the
# steady protocol) of the three delay models and the passive damper, 200 frequencies.
name: transmissibility_dense
axes:
  delay_model: [paper, force, coefficient, passive]
  tau_s: [0.01]
  freq_hz: {start: 0.5, stop: 20.0, num: 200}
compute: [dde_paper, dde_steady]
settings:
  chunk_points: 50
plots:
  - {kind: curve, name: transmissibility_paper_protocol, x: freq_hz, value: dde_paper_transmissibility_max,
     series: delay_model, log_y: true}
  - {kind: curve, name: transmissibility_steady_h1, x: freq_hz, value: dde_steady_transmissibility_h1,
     series: delay_model, log_y: true}
