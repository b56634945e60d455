# Dryden turbulence and 1 - cos gusts: 4 gusts x 3 intensities, 50 seeds each = 600 cases.
name: turbulence
description: >-
  The nominal manoeuvre in MIL-HDBK-1797 Dryden turbulence (light, moderate,
  severe at the initial 5000 m: sigma 1.32, 2.38, 6.65 m/s, L = 533.4 m) and
  a vertical 1 - cos gust of 0, 1, 2 or 4 m/s peak (from t = 5 s, 2 s long),
  50 noise seeds per combination (one series per case, shared by both
  models).  Still air is not in the grid: its seeds would be identical runs;
  the gust sweep in still air is studies/gusts.yaml (4 cases).  Read the
  verdict classes, not the adequate fraction: two models that both lose
  tracking are adequate.
grid:
  atmosphere.gust.w_max: [0.0, 1.0, 2.0, 4.0]     # [m/s]
  atmosphere.turbulence.intensity: [light, moderate, severe]
seeds: {n: 50, first: 1}
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
