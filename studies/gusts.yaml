# The 1 - cos gusts of studies/turbulence.yaml in still air, each sign: 7 cases.
name: gusts
description: >-
  The nominal manoeuvre through a vertical 1 - cos gust (from t = 5 s, 2 s
  long) of -4 to +4 m/s peak in still air: the reference for the turbulence
  study's gust groups (which add Dryden turbulence), one run per gust.
grid:
  atmosphere.gust.w_max: [-4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0]     # [m/s]
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
