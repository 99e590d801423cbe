# The paper's Figs. 5 and 6: the largest real part of the averaged slow flow's eigenvalues
# against tau at three frequencies (curves) and over the (tau, f) plane (heat map).
name: paper_fig5_fig6
axes:
  delay_model: [paper]
  tau_s: {start: 0.0, stop: 0.25, num: 51}
  freq_hz: {start: 0.5, stop: 20.0, num: 40}
compute: [averaging]
settings:
  chunk_points: 40
plots:
  - {kind: heatmap, name: fig6_stability_map, x: tau_s, y: freq_hz, value: averaging_max_real_eig_per_s}
  - {kind: curve, name: fig5_stability_vs_tau_5Hz, x: tau_s, value: averaging_max_real_eig_per_s,
     where: {freq_hz: 5.0}}
