# The tracking band against the horizon: 3 horizons x 61 thrusts = 183 grid cases, then refinement.
name: horizon
description: >-
  How wide is the band of thrust over which each model tracks the
  reference, and how does it depend on the horizon?  The nominal case
  (9300 kg) over half, one and two periods of the reference (15.7, 31.4 and
  62.8 s) at thrusts from 44 to 49 kN, every 2 N from 45 080 to 45 180 N
  (over two periods each band is only a few newtons wide and a coarser grid
  steps over it); refine bisects, along the thrust, every change of the
  pair's transfer class (both_track, unconservative, conservative, neither) to 0.5 N,
  so boundary.parquet gives each model's band edges per horizon.  The band
  narrows quickly with the horizon: the speed is unstable on the tracking
  manifold (zero_dynamics_max > 0), so a thrust error grows until tracking
  is lost; t_lost says when.
grid:
  simulation.t_end: [15.7, 31.4, 62.8]              # [s]
  engine.thrust: [44000.0, 44400.0, 44800.0, 45080.0, 45082.0, 45084.0, 45086.0, 45088.0, 45090.0, 45092.0, 45094.0, 45096.0, 45098.0, 45100.0, 45102.0, 45104.0, 45106.0, 45108.0, 45110.0, 45112.0, 45114.0, 45116.0, 45118.0, 45120.0, 45122.0, 45124.0, 45126.0, 45128.0, 45130.0, 45132.0, 45134.0, 45136.0, 45138.0, 45140.0, 45142.0, 45144.0, 45146.0, 45148.0, 45150.0, 45152.0, 45154.0, 45156.0, 45158.0, 45160.0, 45162.0, 45164.0, 45166.0, 45168.0, 45170.0, 45172.0, 45174.0, 45176.0, 45178.0, 45180.0,
                  45500.0, 46000.0, 46500.0, 47000.0, 47500.0, 48000.0, 49000.0]  # [N]
models: [simplified, full]
simulation: {dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
refine:
  target: transfer
  axes: [engine.thrust]
  tolerance: {engine.thrust: 0.5}
  max_cases: 1000
