# The tracking band against the horizon: 3 horizons x 9 thrusts = 27 grid cases, then refinement.
name: horizon
description: >-
  How wide is the band of thrust over which each model tracks the
  reference, and how does it depend on the horizon?  The nominal case
  (9300 kg) over half, one and two periods of the reference (15.7, 31.4 and
  62.8 s) at thrusts from 44 to 46.4 kN; refine bisects, along the thrust,
  every change of the pair's transfer class (both_track, hazard,
  conservative, neither) to 1 N, so boundary.parquet gives each model's band
  edges per horizon.  The band narrows quickly with the horizon: the speed
  is unstable on the tracking manifold (zero_dynamics_max > 0), so a thrust
  error grows until tracking is lost; t_lost says when.
grid:
  simulation.t_end: [15.7, 31.4, 62.8]              # [s]
  engine.thrust: [44000.0, 44600.0, 44900.0, 45100.0, 45200.0, 45300.0, 45500.0, 45800.0, 46400.0]  # [N]
models: [simplified, full]
simulation: {dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
refine:
  target: transfer
  axes: [engine.thrust]
  tolerance: {engine.thrust: 1.0}
  max_cases: 600
