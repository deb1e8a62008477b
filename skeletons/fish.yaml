description: Adult zebrafish seen from above in a tank (Xu et al., Lie-X fish benchmark), 21 spine keypoints.
keypoints: [s00, s01, s02, s03, s04, s05, s06, s07, s08, s09, s10, s11, s12, s13, s14, s15, s16, s17, s18, s19, s20]
subsets:
  head: [s00, s01, s02, s03, s04, s05, s06]
  tail: [s14, s15, s16, s17, s18, s19, s20]
camera:  # top-mounted light-field camera, 1024 x 1024
  width: 1024
  height: 1024
  fx: 2400.0
  fy: 2400.0
  cx: 512.0
  cy: 512.0
  view: top
  distance: [0.24, 0.32]
  sensor: light_field
cube_mm: 50
crop: {floor_band: [3, 200]}  # mm above the tank bottom
synth:
  crop_px: 160
  scale: [0.85, 1.15]
  bone_jitter: 0.05
  visible_tol_mm: 6
  min_fill: 0.002
  pose: {sigma: 0.45, rho: 0.85, uniform: 0.1}
  placement: {yaw: 360, tilt: 20}
  background: {kind: arena, floor_gap: [0.01, 0.08]}
  arena: {kinds: [tank, round_tank]}
  noise:
    model: light_field
    axial: [0.0004, 0.0, 0.0]
    lateral_px: 0.3
    blur_px: 1.0
    step: 0.0005
    shadow: false
    disparity_step: 0.0
    grazing_deg: 84
    dropout: 0.002
    blobs: 0.2
    range: [0.1, 2.0]
