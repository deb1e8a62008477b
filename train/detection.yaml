# The learned centre detector and its verifier per built-in object: the settings make detection and
# make bench-fullframe train with (key=value overrides go on top; a skeleton without a section takes the
# dataclasses' defaults). Why each, with the figures: the comments above bench/fullframe.py's detection_steps, RESULTS.md.
mouse:
  # two detectors trained alike, averaged: behind one verifier two single trainings found 71 and 76 of test_full's
  # 86 frames with the object, the pair 79
  detector: {members: 2}
  # wider and longer: on detect_val 199 of 227 found against 194 with 2000 steps at width 16
  verifier: {steps: 5000, width: 24}
fish:
  # the centre's depth predicted, not read from the map under the peak (under a thin fish it is often the tank's bottom)
  detector: {depth_head: true}
  verifier: {steps: 2000}
hand:
  verifier: {steps: 2000, members: 2}  # two networks, their probabilities averaged: detect_val 436 -> 451 of 489 found
