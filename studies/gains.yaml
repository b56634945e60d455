# 3 x 3 x 3 = 27 cases.
name: gains
description: >-
  Gain sensitivity: a full grid over a1 (theta error), a2 (alpha error) and
  a3 (pitch-rate error), each at half, nominal and twice its nominal value,
  with a4 (pitch error) held at its nominal -1.  A grid rather than a zip, so
  that every combination of the three error dynamics' speeds is covered.
base:
  gains: {a4: -1}
grid:
  gains.a1: [-0.5, -1, -2]
  gains.a2: [-1, -2, -4]
  gains.a3: [-2, -4, -8]
