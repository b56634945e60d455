# Global sensitivity (Sobol', Saltelli's scheme): 64 x (7 + 2) = 576 cases.
name: sensitivity
description: >-
  Which inputs decide how well the controller tracks and how far the full
  model departs from the simplified one: Sobol' first-order and total
  indices over mass and thrust (+-1 %), air density (+-1 %), the
  stabilizer's lift CY_dm (0-1) and the gains a1, a2, a3 (a quarter to
  twice the nominal rates), over the first half period of the manoeuvre.
sample:
  method: sobol
  n: 64                                # base points, a power of 2
  seed: 2024
  ranges:
    aircraft.mass: [9207, 9393]        # [kg]
    engine.thrust: [44748, 45652]      # [N]
    atmosphere.rho_scale: [0.99, 1.01]
    aircraft.CY_dm: [0.0, 1.0]
    gains.a1: [-2.0, -0.5]             # [1/s]
    gains.a2: [-4.0, -1.0]
    gains.a3: [-8.0, -2.0]
models: [simplified, full]
simulation: {t_end: 15.7, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
sensitivity:
  outputs: [B1, max_abs_e_theta_full, max_abs_e_theta_simplified, frac_dP_limited_full]
