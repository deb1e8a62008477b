"""ONNX export of a run with the forward-kinematics layer inside, checked against torch."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from infer.timing import calls_per_second
from train.levels import levelled
from train.run import load_model


class Exported(nn.Module):
    """(image (B, 1, R, R), centre (B, 3) mm) -> keypoints (B, T, 3) in cube units."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, image: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
        return self.model(image, center)


def export_onnx(run: Path, out: Path, batch: int = 1) -> dict[str, Any]:
    """Write ``out``; return the largest difference to torch on random inputs and both FPS."""
    import onnxruntime as ort

    cfg, skel, model, cube = load_model(run)
    wrapper = Exported(levelled(model)).eval()  # a seq network on a tree: each level's stages at once (train.levels)
    gen = torch.Generator().manual_seed(0)
    image = torch.rand(batch, 1, cfg.model_px, cfg.model_px, generator=gen) * 2 - 1
    center = torch.tensor([[10.0, -5.0, 650.0]]).repeat(batch, 1)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(wrapper, (image, center), str(out), input_names=["image", "center"], output_names=["keypoints"],
                      opset_version=17, dynamo=False, dynamic_axes={"image": {0: "batch"}, "center": {0: "batch"}, "keypoints": {0: "batch"}})
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 2
    sess = ort.InferenceSession(str(out), opts, providers=["CPUExecutionProvider"])
    names = {i.name for i in sess.get_inputs()}  # para does not use the centre: the exporter drops it

    def feed(n: int) -> dict[str, np.ndarray]:
        return {k: v[:n].numpy() for k, v in (("image", image), ("center", center)) if k in names}

    with torch.no_grad():
        ref = wrapper(image, center).numpy()
    got = sess.run(None, feed(batch))[0]
    return {"onnx": str(out), "max_abs_diff": float(np.abs(got - ref).max()),
            "onnxruntime_fps_batch1": calls_per_second(lambda: sess.run(None, feed(1)), 50),
            "torch_fps_batch1": calls_per_second(torch.no_grad()(lambda: wrapper(image[:1], center[:1])), 50)}
