# 3 thrusts x 4 failure times x 2 fractions = 24 cases, without a schedule written by hand.
name: failure_sweep
description: >-
  Partial engine failure at three initial thrusts (nominal and +-1 %): the thrust
  steps to 75 % or 50 % of the case's thrust at t = 5, 10, 15 or 20 s.
grid:
  engine.thrust: [44748, 45200, 45652]
  engine.failure: {t: [5, 10, 15, 20], fraction: [0.75, 0.5]}
