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
