# Global sensitivity (Sobol', Saltelli's scheme): 512 x (8 + 2) = 5120 cases.
name: sensitivity
description: >-
  Which inputs decide how well the controller tracks and how far the full
  model departs from the simplified one: Sobol' first-order and total
  indices over the plant's mass and thrust (+-1 %), air density (+-1 %),
  the stabilizer's lift CY_dm (0-1), what the controller believes the mass
  and thrust are (+-1 %: belief errors) and the gains a1, a2 (half to twice
  the nominal rates), over the first 10 s of the manoeuvre.  n = 512 keeps
  every total index's 95 % interval of the ranked outputs within about
  +-0.09 (at n = 256 they reached +-0.12); the cases cost about 13 ms of CPU
  each (about 70 s of CPU in all).  The simplified model's tracking error is
  not ranked: a few cases that lose tracking carry its variance, and its
  intervals stay near +-0.3 even at n = 512.
sample:
  method: sobol
  n: 512                                    # base points, a power of 2
  seed: 2024
  ranges:
    aircraft.mass: [9207, 9393]             # [kg]
    engine.thrust: [44748, 45652]           # [N]
    atmosphere.rho_scale: [0.99, 1.01]
    aircraft.CY_dm: [0.0, 1.0]
    controller.aircraft.mass: [9207, 9393]  # the controller's belief [kg]
    controller.engine.thrust: [44748, 45652]  # the controller's belief [N]
    gains.a1: [-2.0, -0.5]                  # [1/s]
    gains.a2: [-4.0, -1.0]
models: [simplified, full]
simulation: {t_end: 10.0, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
sensitivity:
  outputs: [B1, track_error_full, rms_error_full, nozzle_margin_full, max_abs_e_theta_full]
