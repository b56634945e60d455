# Belief error in the controller's lift slope CY_alpha, located by refine: the plant nominal.
name: beliefs_cy_alpha
description: >-
  How far may the controller's belief of the lift slope CY_alpha be off (the plant
  nominal: 2.0 1/rad) before a model stops tracking over one period (31.4 s)?
  Three grid beliefs (1.96, 2.0, 2.04), then boundary refinement of
  tracking_simplified and tracking_full along the belief to 0.0001 1/rad: each
  model's limit on each side is in boundary.parquet.
grid:
  controller.aircraft.CY_alpha: [1.96, 2.0, 2.04]  # [1/rad]
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
refine:
  target: [tracking_simplified, tracking_full]
  axes: [controller.aircraft.CY_alpha]
  tolerance: {controller.aircraft.CY_alpha: 0.0001}
  max_cases: 200
