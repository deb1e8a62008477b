# The learned centre detector and its verifier per built-in object: the settings make detection and
# make bench-fullframe train with (key=value overrides go on top; a skeleton without a section takes the
# dataclasses' defaults). Why each, with the figures: the comments above bench/fullframe.py's detection_steps, RESULTS.md.
mouse:
  # two detectors trained alike, averaged: behind one verifier two single trainings found 71 and 76 of test_full's
  # 86 frames with the object, the pair 79; on detect_train's first 2000 frames (the verifier learns from all 6000)
  detector: {members: 2, frames: 2000}
  # wider and longer: on detect_val 199 of 227 found against 194 with 2000 steps at width 16; mined from 6000 frames
  # (not 2000) and trained 10000 steps (not 5000). The whole pipeline on detect_val (found of 706, reported of 194, wrong
  # objects; cost = misses + 5 x (reported + wrong)): 2000 frames, 5000 steps, seed 0: 632, 0, 1 (79); 6000 and 10000,
  # seed 0: 641, 1, 0 (70); seed 1: 637, 0, 0 (69), kept; seed 0 with 2 torch threads: 648, 0, 0 (58), which the bench's
  # one thread does not reproduce. The three new trainings on test_full: 315, 311, 321 of 359 found (the old 313),
  # 1, 0, 0 of 41 reported: a training's seed moves the found count by as much as the change did
  # On make detection's own data (mazes in training) against the old verifier trained on the same frames: 305 against
  # 301 of 360 found, but 1 against 0 of 40 empty frames reported (README, "Your own recording"): not a clear gain
  # views=4: the probability averaged over the cube's four flips (the same network; its thresholds chosen with them on
  # detect_val, 0.992 / 0.410 -> 0.962 / 0.255). The whole pipeline (seq, no background; found right, wrong, reported;
  # cost) one view -> 4 (8): detect_val 639, 0, 0 (67) -> 648, 0, 0 (58) (641, 0, 0: 65); test_full 313 -> 319 of 359
  # (319), 0 of 41 reported; the held-out mazes 106 -> 119 of 365 (110). The fish's detect_val chose 8 (cost 31 -> 19;
  # 4 views 28), but its test_full reported 2 of 52 empty frames instead of 1 and its pipeline is the slowest: it keeps
  # one. The hand's 2 views (it is never trained upside down): detect_val cost 47 -> 50, so one
  verifier: {steps: 10000, width: 24, seed: 1, views: 4}
fish:
  # the centre's depth predicted, not read from the map under the peak (under a thin fish it is often the tank's bottom)
  detector: {depth_head: true}
  verifier: {steps: 2000}
hand:
  verifier: {steps: 2000, members: 2}  # two networks, their probabilities averaged: detect_val 436 -> 451 of 489 found
