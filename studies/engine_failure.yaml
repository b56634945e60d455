# 8 thrust schedules x 2 values of CY_dm = 16 cases.
name: engine_failure
description: >-
  Partial engine failure: the thrust steps from the nominal 45200 N down to
  75 % (33900 N) or 50 % (22600 N) at t = 5, 10, 15 or 20 s, with the
  simplified-model lift (CY_dm 0) and the nominal CY_dm 0.3.
grid:
  engine.schedule:
    - [[0, 45200], [5, 33900]]
    - [[0, 45200], [10, 33900]]
    - [[0, 45200], [15, 33900]]
    - [[0, 45200], [20, 33900]]
    - [[0, 45200], [5, 22600]]
    - [[0, 45200], [10, 22600]]
    - [[0, 45200], [15, 22600]]
    - [[0, 45200], [20, 22600]]
  aircraft.CY_dm: [0.0, 0.3]
