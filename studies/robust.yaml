# The default study: 3 x 3 x 3 x 4 x 3 = 324 cases.
name: robust
description: >-
  Robustness of the nominal manoeuvre to mass, thrust, density, the
  stabilizer's lift CY_dm and the gains.  The design does not control the
  speed, and near alpha = 45 deg the speed is unstable: +-1 % of mass or
  thrust alone drives the nozzle dP to its limit within about 10 s and
  tracking is lost.  The grid therefore spans both regions, tracking held
  (nominal mass and thrust) and nozzle saturated (+-1 %), so the boundary is
  visible in the results; this is a property of the design, not a bug.
grid:
  aircraft.mass: [9207, 9300, 9393]          # -1 %, nominal, +1 %  [kg]
  engine.thrust: [44748, 45200, 45652]       # -1 %, nominal, +1 %  [N]
  atmosphere.rho_scale: [0.99, 1.0, 1.01]
  aircraft.CY_dm: [0.0, 0.3, 0.6, 1.0]       # 0: the full model equals the simplified one
  gains:                                     # whole mappings: slow, nominal, fast
    - {a1: -0.5, a2: -1, a3: -2, a4: -0.5}
    - {a1: -1, a2: -2, a3: -4, a4: -1}
    - {a1: -2, a2: -4, a3: -8, a4: -2}
models: [simplified, full]
# rtol 1e-7 / atol 1e-9 instead of the nominal 1e-8 / 1e-10, for speed: fewer
# steps per run (a nominal run needs ~2100 right-hand sides at rtol 1e-8, ~900
# at 1e-6), with integration errors still far below the adequacy tolerances.
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
