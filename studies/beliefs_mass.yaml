# Belief error in the controller's mass, located by refine: the plant nominal.
name: beliefs_mass
description: >-
  How far may the controller's belief of the mass be off (the plant
  nominal: 9300 kg) before a model stops tracking over one period (31.4 s)?
  Three grid beliefs (9160.0, 9300.0, 9440.0), then boundary refinement of
  tracking_simplified and tracking_full along the belief to 0.5 kg: each
  model's limit on each side is in boundary.parquet.
grid:
  controller.aircraft.mass: [9160.0, 9300.0, 9440.0]  # [kg]
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
refine:
  target: [tracking_simplified, tracking_full]
  axes: [controller.aircraft.mass]
  tolerance: {controller.aircraft.mass: 0.5}
  max_cases: 200
