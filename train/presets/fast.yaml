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
    # Patches from a 3x finer crop (para sees its block centres), 0.25 cube at 32 px: half para's pitch.
    # Mouse, 4000 train / 500 val with arenas, 1000 steps per stage, seq / para on val: patch 0.5 from para's
    # own crop, root at the crop centre 0.990; root at para's root estimate 0.973; + 3x crop, patch 0.25
    # 0.959; patch 0.35 at 48 px 0.978; motion_scale 1.0 instead of 0.1 0.960 (3 of 5 stages reset).
    upsample: 3
    patch: 0.25
    root_anchor: estimate
    steps: 2500  # per stage; 1000 gave mouse seq/para 0.92, 2500 0.90 (val, 30k train, before the 3x crop)
    ablation_steps: 200
mouse:
  # Three sweeps down the chain, each with stages of its own (seed 0, table data, para 10.51 mm on val): seq 9.27 mm
  # after one, 8.92 after two, 8.80 after three (seq / para 0.882, 0.849, 0.837). Network FPS as a fraction of para's in the
  # same eval, one sweep -> three: 0.25 -> 0.11 at batch 1, 0.31 -> 0.15 at batch 64 (215 and 868 FPS in RESULTS.md).
  seq: {sweeps: 3}
fish:
  # para's twists down the chain hung from its middle keypoint (10 hops to either end instead of 20 from the head):
  # validation, table data, seeds 0 / 1 / 2: 2.530 / 2.657 / 2.533 mm (mean 2.573) against 2.467 / 2.729 / 2.710
  # (2.635) from the head; the baseline 2.604 / 2.696 / 2.585 (2.628).
  para_root: centre
  seq: {steps: 2000, patch: 0.2}  # 10 mm at 32 px: 0.31 mm/px against the global crop's 0.78
hand:
  seq: {steps: 2000}
