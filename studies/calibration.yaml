# 31 cases: the nominal manoeuvre with the stabilizer's lift CY_dm from 0 to 3.
name: calibration
description: >-
  Calibration of the adequacy checks: the nominal case with the stabilizer's
  lift CY_dm, the term the simplified model leaves out, from 0 (the two models
  are the same equations) to 3 in steps of 0.1.  Every check should pass at 0
  and stop passing somewhere along the axis; where each one flips is the scale
  of the model difference it can see.  The theta eigenvalue of the full
  model's canonical spectrum weakens from -1 towards 0 (near CY_dm = 2) as the
  lift term grows.
grid:
  aircraft.CY_dm: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0,
                   1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0,
                   2.1, 2.2, 2.3, 2.4, 2.5, 2.6, 2.7, 2.8, 2.9, 3.0]
models: [simplified, full]
