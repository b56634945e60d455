# Belief error in the controller's thrust, located by refine: the plant nominal.
name: beliefs_thrust
description: >-
  How far may the controller's belief of the thrust be off (the plant
  nominal: 45 200 N) before a model stops tracking over one period (31.4 s)?
  Three grid beliefs (44000.0, 45200.0, 46400.0), then boundary refinement of
  tracking_simplified and tracking_full along the belief to 2.0 N: each
  model's limit on each side is in boundary.parquet.
grid:
  controller.engine.thrust: [44000.0, 45200.0, 46400.0]  # [N]
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
refine:
  target: [tracking_simplified, tracking_full]
  axes: [controller.engine.thrust]
  tolerance: {controller.engine.thrust: 2.0}
  max_cases: 200
