# The learned centre detector and its verifier per built-in object: the settings make detection and
# make bench-fullframe train with (key=value overrides go on top; a skeleton without a section takes the
# dataclasses' defaults). Why each, with the figures: the comments above bench/fullframe.py's detection_steps, RESULTS.md.
mouse:
  # two detectors trained alike, averaged: behind one verifier two single trainings found 71 and 76 of test_full's
  # 86 frames with the object, the pair 79; on detect_train's first 2000 frames (the verifier learns from all 6000)
  detector: {members: 2, frames: 2000}
  # wider and longer: on detect_val 199 of 227 found against 194 with 2000 steps at width 16; mined from 6000 frames
  # (not 2000) and trained 10000 steps (not 5000), the whole pipeline on detect_val found 632 -> 648 of 706, 0 -> 0 of 194
  # empty frames reported, wrong objects 1 -> 0
  verifier: {steps: 10000, width: 24}
fish:
  # the centre's depth predicted, not read from the map under the peak (under a thin fish it is often the tank's bottom)
  detector: {depth_head: true}
  verifier: {steps: 2000}
hand:
  verifier: {steps: 2000, members: 2}  # two networks, their probabilities averaged: detect_val 436 -> 451 of 489 found
