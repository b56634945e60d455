# The tracking band at a theta tolerance of 3.0 deg: 101 grid cases, then refinement.
name: band_tolerance_3deg
description: >-
  The band of thrust over which each model tracks the reference when the
  theta tolerance is 3.0 deg instead of the default 1.5 deg (the other
  tolerances at their defaults): the nominal case (9300 kg, 58.9 m/s) over
  one period (31.4 s) at thrusts from 43 to 48 kN every 50 N; refine
  bisects every change of tracking_simplified and tracking_full along the
  thrust to 0.5 N.  Compare with the 58.9 m/s line of
  studies/band_speed.yaml (the default tolerance).
grid:
  engine.thrust: [43000.0, 43050.0, 43100.0, 43150.0, 43200.0, 43250.0, 43300.0, 43350.0, 43400.0, 43450.0, 43500.0, 43550.0, 43600.0, 43650.0, 43700.0, 43750.0, 43800.0, 43850.0, 43900.0, 43950.0, 44000.0, 44050.0, 44100.0, 44150.0, 44200.0, 44250.0, 44300.0, 44350.0, 44400.0, 44450.0, 44500.0, 44550.0, 44600.0, 44650.0, 44700.0, 44750.0, 44800.0, 44850.0, 44900.0, 44950.0, 45000.0, 45050.0, 45100.0, 45150.0, 45200.0, 45250.0, 45300.0, 45350.0, 45400.0, 45450.0, 45500.0, 45550.0, 45600.0, 45650.0, 45700.0, 45750.0, 45800.0, 45850.0, 45900.0, 45950.0, 46000.0, 46050.0, 46100.0, 46150.0, 46200.0, 46250.0, 46300.0, 46350.0, 46400.0, 46450.0, 46500.0, 46550.0, 46600.0, 46650.0, 46700.0, 46750.0, 46800.0, 46850.0, 46900.0, 46950.0, 47000.0, 47050.0, 47100.0, 47150.0, 47200.0, 47250.0, 47300.0, 47350.0, 47400.0, 47450.0, 47500.0, 47550.0, 47600.0, 47650.0, 47700.0, 47750.0, 47800.0, 47850.0, 47900.0, 47950.0, 48000.0]  # [N]
adequacy: {tolerances: {theta_deg: 3.0}}
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
refine:
  target: [tracking_simplified, tracking_full]
  axes: [engine.thrust]
  tolerance: {engine.thrust: 0.5}
  max_cases: 2000
