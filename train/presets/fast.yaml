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
    steps: 2500  # per stage; 1000 gave mouse seq/para 0.92, 2500 0.90 (val, 30k train)
    ablation_steps: 200
fish:
  seq: {steps: 2000, patch: 0.4}
hand:
  seq: {steps: 2000}
