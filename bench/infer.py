"""make bench-infer: frames/s at batch 1 with 2 threads for para and seq (all stages, patch
extraction and FK included) per object, fast and paper presets, torch and onnxruntime
(randomly initialised networks: speed does not depend on the weights)."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import torch

import skeletons
from infer.export import Exported
from infer.timing import calls_per_second
from train.config import resolve
from train.methods import build


def model_for(obj: str, method: str, preset: str) -> tuple[torch.nn.Module, int]:
    cfg = resolve(obj, method, preset)
    skel = skeletons.load(obj)
    torch.manual_seed(0)
    model = build(cfg, skel, 150.0)
    for p in model.parameters():  # untrained heads are zero; give every stage real work
        if p.dim() == 2 and not p.any():
            torch.nn.init.normal_(p, std=1e-3)
    return Exported(model).eval(), cfg.model_px


@torch.no_grad()
def measure(obj: str, method: str, preset: str, folder: Path, threads: int) -> tuple[float, float, float]:
    """(torch FPS, onnxruntime FPS, largest output difference) at batch 1."""
    import onnxruntime as ort

    model, px = model_for(obj, method, preset)
    image = torch.rand(1, 1, px, px) * 2 - 1
    center = torch.tensor([[5.0, -3.0, 650.0]])
    repeats = 30 if preset == "fast" else 5
    t_fps = calls_per_second(lambda: model(image, center), repeats)
    path = folder / f"{preset}-{obj}-{method}.onnx"
    torch.onnx.export(model, (image, center), str(path), input_names=["image", "center"], output_names=["keypoints"],
                      opset_version=17, dynamo=False)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    names = {i.name for i in sess.get_inputs()}
    feed = {k: v for k, v in (("image", image.numpy()), ("center", center.numpy())) if k in names}
    o_fps = calls_per_second(lambda: sess.run(None, feed), repeats)
    diff = float(np.abs(sess.run(None, feed)[0] - model(image, center).numpy()).max())
    return t_fps, o_fps, diff


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--presets", nargs="+", default=["fast", "paper"])
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"{'preset':6s} {'object':6s} {'method':6s} {'torch FPS':>10s} {'onnxruntime FPS':>16s}")
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            for obj in ("mouse", "fish", "hand"):
                for method in ("para", "seq"):
                    t_fps, o_fps, diff = measure(obj, method, preset, Path(tmp), args.threads)
                    print(f"{preset:6s} {obj:6s} {method:6s} {t_fps:10.0f} {o_fps:16.0f}   (max diff {diff:.1e})")


if __name__ == "__main__":
    main()
