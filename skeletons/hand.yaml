description: Right human hand seen by a front-view Kinect (NYU hand benchmark), palm-rooted tree of 23 keypoints.
keypoints:
  [palm, wrist_radial, wrist_ulnar,
   index_mcp, index_pip, index_dip, index_tip,
   middle_mcp, middle_pip, middle_dip, middle_tip,
   ring_mcp, ring_pip, ring_dip, ring_tip,
   pinky_mcp, pinky_pip, pinky_dip, pinky_tip,
   thumb_cmc, thumb_mcp, thumb_ip, thumb_tip]
subsets:
  # NYU's 14 evaluation joints [0, 3, 6, 9, 12, 15, 18, 21, 24, 25, 27, 30, 31, 32], same order:
  # pinky tip and middle, ring tip and middle, middle tip and middle, index tip and middle,
  # thumb tip, middle and base, two wrist points, palm centre.
  nyu14: [pinky_tip, pinky_pip, ring_tip, ring_pip, middle_tip, middle_pip, index_tip, index_pip,
          thumb_tip, thumb_ip, thumb_mcp, wrist_ulnar, wrist_radial, palm]
  tips: [thumb_tip, index_tip, middle_tip, ring_tip, pinky_tip]
camera:  # NYU's Kinect v1
  width: 640
  height: 480
  fx: 588.03
  fy: 587.07
  cx: 320.0
  cy: 240.0
  view: front
  distance: [0.5, 0.9]
  sensor: structured_light
cube_mm: 300
crop: {gate_mm: 150}  # the hand is the nearest thing: depth within 150 mm of its nearest pixel
synth:
  crop_px: 128
  scale: [0.85, 1.15]
  bone_jitter: 0.05
  visible_tol_mm: 30
  pose: {sigma: 0.55, rho: 0.7, uniform: 0.15}
  placement: {roll: 140, turn: 50, flip: 0.3}
  background: {kind: arena}
  arena: {kinds: [desk, room]}
  noise: {model: structured_light}
