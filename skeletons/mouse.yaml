description: Lab mouse seen from above (Xu et al., Lie-X mouse benchmark), 5 keypoints along the spine.
keypoints: [head, neck, back, hip, tail_base]
subsets:
  spine: [head, neck, back, hip, tail_base]
camera:  # PrimeSense Carmine 1.09, top-mounted over the cage
  width: 640
  height: 480
  fx: 570.3
  fy: 570.3
  cx: 320.0
  cy: 240.0
  view: top
  distance: [0.55, 0.75]
  sensor: structured_light
cube_mm: 150
crop: {floor_band: [4, 60]}  # mm above the cage floor: the mouse's points (walls above become background)
synth:
  crop_px: 128
  scale: [0.85, 1.15]
  bone_jitter: 0.06
  visible_tol_mm: 25
  placement: {yaw: 360, tilt: 12}
  background: {kind: arena, floor_gap: [0.0, 0.003]}
  arena: {kinds: [open_square, open_round, plus_maze, y_maze, home_cage, operant]}
  noise: {model: structured_light}
