# Dryden turbulence and 1 - cos gusts: 4 gusts x 4 intensities, 50 seeds each = 800 cases.
name: turbulence
description: >-
  The nominal manoeuvre in MIL-HDBK-1797 Dryden turbulence (none, light,
  moderate, severe at the initial 5000 m: sigma 0, 1.32, 2.38, 6.65 m/s,
  L = 533.4 m) and a vertical 1 - cos gust of 0, 1, 2 or 4 m/s peak (from
  t = 5 s, 2 s long), 50 noise seeds per combination (one series per case,
  shared by both models).  Intensity 'none' is the gust sweep in still air:
  its 50 seeds are 50 identical runs.
grid:
  atmosphere.gust.w_max: [0.0, 1.0, 2.0, 4.0]     # [m/s]
  atmosphere.turbulence.intensity: [none, light, moderate, severe]
seeds: {n: 50, first: 1}
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
