# What the controller does not know: 5 x 5 x 3 x 3 = 225 cases, the truth nominal.
name: mismatch
description: >-
  The plant is the nominal aircraft; the controller believes other values of
  mass (-1 %, -0.2 %, 0, +0.2 %, +1 %), thrust (-2 %, -0.5 %, 0, +0.5 %, +2 %),
  elevator power Cm_dm (+-20 %) and lift slope CY_alpha (+-2 %).  Every axis
  holds the true value, so the one-at-a-time errors are slices of the grid.
  The maps show mass x thrust beliefs, faceted by CY_alpha, aggregated (worst
  case) over Cm_dm.
grid:
  controller.aircraft.mass: [9207, 9281.4, 9300, 9318.6, 9393]      # [kg]
  controller.engine.thrust: [44296, 44974, 45200, 45426, 46104]     # [N]
  controller.aircraft.CY_alpha: [1.96, 2.0, 2.04]
  controller.aircraft.Cm_dm: [-0.96, -1.2, -1.44]
models: [simplified, full]
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
