"""train.levels: a tree's stages run level by level give Seq's keypoints (its stage-by-stage path is the
oracle), in a third of the ONNX ops; a chain stays a Seq."""

from __future__ import annotations

import io
import warnings

import pytest
import torch

import skeletons
from train.config import resolve
from train.levels import LevelSeq, levelled
from train.models import Para, Seq


def _seq(obj: str, *extra: str) -> Seq:
    """A fast-preset seq network of ``obj`` whose para and every stage act (random weights), its crop size as ``px``."""
    cfg = resolve(obj, "seq", "fast", ["data=unused", "runs=unused", *extra])
    skel = skeletons.load(obj)
    torch.manual_seed(4)
    model = Seq(cfg, skel, 150.0, Para(cfg, skel, 150.0))
    for p in model.parameters():
        p.data.add_(0.05 * torch.randn_like(p))
    model.px_in = cfg.model_px
    return model.eval()


def _inputs(model: Seq, b: int) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(b)
    px = model.px_in
    image = torch.rand(b, 1, px, px, generator=gen) * 1.2 - 0.6
    return image, torch.tensor([[12.0, -8.0, 640.0]]).repeat(b, 1)


@pytest.mark.parametrize("sweeps", [1, 2])
def test_a_hand_run_level_by_level_gives_seqs_keypoints(sweeps: int) -> None:
    seq = _seq("hand", f"seq.sweeps={sweeps}")
    lv = levelled(seq)
    assert isinstance(lv, LevelSeq) and [len(level) for level in lv.levels] == [1, 7, 5, 5, 5]
    image, center = _inputs(seq, 6)
    with torch.no_grad():
        want, got = seq(image, center), lv(image, center)
        moved = (want - seq.refine(image, center, seq.initial(image), 0)[0]).norm(dim=-1)
    assert moved.min() > 1e-3  # every keypoint moved by the stages: the comparison sees each of them
    assert (got - want).abs().max() < 1e-5


def test_a_chain_is_left_as_it_is() -> None:
    seq = _seq("fish")
    assert levelled(seq) is seq


def test_the_hands_levels_export_in_a_third_of_the_ops() -> None:
    import onnx

    seq = _seq("hand")
    image, center = _inputs(seq, 1)
    sizes = []
    for module in (seq, levelled(seq)):
        buf = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(module, (image, center), buf, opset_version=17, dynamo=False)
        sizes.append(sum(n.op_type != "Constant" for n in onnx.load_from_string(buf.getvalue()).graph.node))
    assert sizes[1] < 0.4 * sizes[0], sizes
