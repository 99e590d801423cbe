# The (tau, f) stability map of the three delay models: averaging, Floquet and from-rest
# verdicts (skyhook-stability --map's computation), 21 delays x 20 frequencies each.
name: stability_map
axes:
  delay_model: [paper, force, coefficient]
  tau_s: {start: 0.0, stop: 0.2, num: 21}
  freq_hz: {start: 1.0, stop: 20.0, num: 20}
compute: [stability]
settings:
  chunk_points: 20
plots:
  - {kind: stability_map, name: stability_map}
  - {kind: heatmap, name: floquet_max_modulus, x: tau_s, y: freq_hz, value: floquet_max_modulus, facet: delay_model}
