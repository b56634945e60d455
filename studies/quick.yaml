# A smoke test of the whole pipeline: 4 cases, a few seconds on a laptop.
name: quick
description: >-
  Smoke test: the nominal manoeuvre with and without the stabilizer's lift
  (CY_dm 0 / 0.3) at nominal and +1 % thrust.
grid:
  aircraft.CY_dm: [0.0, 0.3]
  engine.thrust: [45200, 45652]
# Looser than the nominal 1e-8 / 1e-10, for speed.
simulation: {t_end: 31.4, dt_out: 0.05, rtol: 1.0e-7, atol: 1.0e-9}
