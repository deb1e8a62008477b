# fast: small networks that train on 2 CPU cores in minutes (the CPU default).
default:
  input_px: 64
  net:
    layers: [{out: 16, k: 5, stride: 2}, {out: 32, k: 3, stride: 2}, {out: 64, k: 3, stride: 2}]
    fc: [256, 128]
  batch: 64
  lr: 0.001
  steps: 6000
  eval_every: 1000
  seq:
    net: {layers: [{out: 16, k: 3, stride: 2}, {out: 32, k: 3, stride: 2}], fc: [128]}
    input_px: 32
    patch: 0.5
    steps: 250
mouse:
  floor_band: [4, 60]
fish:
  floor_band: [3, 200]
  seq: {steps: 150, patch: 0.4}
hand:
  gate_mm: 150
