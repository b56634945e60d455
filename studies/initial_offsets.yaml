# 3 x 3 x 3 = 27 cases around the reference start (theta 5 deg, alpha 45 deg, q 0).
name: initial_offsets
description: >-
  Initial offsets from the reference: pitch rate q0 -0.03 / 0 / +0.03 rad/s,
  theta0 5 +- 0.5 deg and alpha0 45 +- 0.3 deg; the nozzle starts trimmed.
grid:
  initial.q: [-0.03, 0.0, 0.03]
  initial.theta_deg: [4.5, 5.0, 5.5]
  initial.alpha_deg: [44.7, 45.0, 45.3]
simulation: {t_end: 31.4}
