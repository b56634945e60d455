# 3 x 5 x 3 = 45 cases around the reference start (theta 5 deg, alpha 45 deg, q 0).
name: initial_offsets
description: >-
  Initial offsets from the reference: pitch rate q0 -0.03 / 0 / +0.03 rad/s,
  alpha0 45 +- 0.3 deg and theta0 from 4.5 to 5.5 deg; the nozzle starts
  trimmed.  Offsets in q and alpha, and theta offsets up to about 0.1 deg,
  converge to the attractor (V -> 0) on the simplified model; larger theta
  offsets excite the uncontrolled speed mode through the trimmed nozzle,
  which saturates, and tracking is lost.  The theta axis shows where the
  basin of the saturated closed loop ends.
grid:
  initial.q: [-0.03, 0.0, 0.03]
  initial.theta_deg: [4.5, 4.9, 5.0, 5.05, 5.5]
  initial.alpha_deg: [44.7, 45.0, 45.3]
simulation: {t_end: 31.4}
