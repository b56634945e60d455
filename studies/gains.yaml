# 3 x 3 x 3 = 27 cases.
name: gains
description: >-
  Gain sensitivity: a full grid over a1 (theta error), a2 (alpha error) and
  a3 (pitch-rate error), each at half, nominal and twice its nominal value,
  with a4 (pitch error) held at its nominal -1.  A grid rather than a zip, so
  that every combination of the three error dynamics' speeds is covered.
  The aircraft starts off the manifolds (q 0.03 rad/s, theta +0.5 deg, alpha
  -0.3 deg, the spec's unsaturated offset): started on them, pitch and q stay
  exactly on their references and a3, a4 would have nothing to act on.
base:
  gains: {a4: -1}
  initial: {q: 0.03, theta_deg: 5.5, alpha_deg: 44.7}
grid:
  gains.a1: [-0.5, -1, -2]
  gains.a2: [-1, -2, -4]
  gains.a3: [-2, -4, -8]
