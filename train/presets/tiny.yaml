# tiny: for tests, seconds on a laptop.
default:
  input_px: 32
  net: {layers: [{out: 8, k: 3, stride: 2}, {out: 16, k: 3, stride: 2}], fc: [64]}
  batch: 16
  lr: 0.002
  steps: 60
  eval_every: 30
  val_samples: 64
  augment: {rotate: 0.0, scale: 0.0, shift: 0.0}
  seq:
    net: {layers: [{out: 8, k: 3, stride: 2}], fc: [32]}
    input_px: 16
    upsample: 3
    patch: 0.25
    root_anchor: estimate
    steps: 20
    ablation_steps: 10
