# paper: the networks of the paper's Tables 1-4, layer by layer (for a GPU).
default:
  batch: 128
  lr: 0.0005
  steps: 60000
  eval_every: 2000
mouse:  # Table 2 at 80 x 80 (no pooling); seq: Table 3 at 40 x 40
  input_px: 80
  net:
    layers: [{out: 32, k: 7, stride: 2}, {out: 128, k: 7, stride: 1}]
    fc: [2048, 128]
  seq:  # patches of a 3x finer crop at half the global crop's pitch
    input_px: 40
    upsample: 3
    patch: 0.25
    root_anchor: estimate
    steps: 20000
    net: {layers: [{out: 16, k: 3, stride: 1}], fc: [1024, 128]}
fish:  # AlexNet at 224 x 224; seq: Table 4 at 100 x 100
  input_px: 224
  net: {alexnet: true, fc: [4096, 4096]}
  seq:  # the 224 px crop is already finer than the 160 px stored samples: no upsampling
    input_px: 100
    patch: 0.2
    root_anchor: estimate
    steps: 10000
    net:
      layers: [{out: 128, k: 7, pool: 4}, {out: 128, k: 7, pool: 4}, {out: 128, k: 7, pool: 4}]
      fc: [2048, 128]
hand:  # Table 4 at 128 x 128; seq: Table 4 at 100 x 100
  input_px: 128
  net:
    layers: [{out: 128, k: 7, pool: 4}, {out: 128, k: 7, pool: 4}, {out: 128, k: 7, pool: 4}]
    fc: [2048, 128]
  seq:  # the stored samples are 128 px, this crop's size: no finer crop to cut patches from
    input_px: 100
    patch: 0.5
    root_anchor: estimate
    steps: 10000
    net:
      layers: [{out: 128, k: 7, pool: 4}, {out: 128, k: 7, pool: 4}, {out: 128, k: 7, pool: 4}]
      fc: [2048, 128]
