# Where tracking is lost in mass x thrust, for both models: a 5 x 9 grid over +-1 %,
# then boundary refinement along both axes to 5 N and 1 kg.
name: boundary
description: >-
  Where the simplified and the full model stop tracking the nominal manoeuvre
  in mass x thrust (+-1 %).  Tracking holds only in a narrow band of thrust
  per mass (the design does not control the speed, so thrust and weight must
  nearly balance); the grid finds the band on every mass line and the
  refinement locates both of its edges for each model, along the thrust to
  5 N and along the mass to 1 kg.
grid:
  aircraft.mass: [9207, 9253.5, 9300, 9346.5, 9393]                                # [kg]
  engine.thrust: [44748, 44861, 44974, 45087, 45200, 45313, 45426, 45539, 45652]   # [N]
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
refine:
  target: [tracking_simplified, tracking_full]
  axes: [engine.thrust, aircraft.mass]
  tolerance: {engine.thrust: 5.0, aircraft.mass: 1.0}
  max_cases: 2000
