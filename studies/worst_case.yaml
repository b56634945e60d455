# Clearance by search (docs/clearance.md): where in this box does S most wrongly promise that F will
# track? The largest tracking error of the full model among the cases where the simplified model
# tracks, over +-0.6 % thrust and +-0.3 % mass, in at most 200 cases.
name: worst_case
description: >-
  The worst misprediction in a thrust x mass box: maximize the full model's tracking error
  where the simplified model still tracks (differential evolution, then a local polish).
search:
  over: {engine.thrust: [44930, 45470], aircraft.mass: [9272, 9328]}
  maximize: track_error_full
  subject_to: {track_error_simplified: {max: 1.0}}
  budget: 200
  seed: 1
