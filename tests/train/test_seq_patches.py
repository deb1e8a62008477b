"""seq's local patches: cut from a crop finer than para's, and the root's centred on para's root estimate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import skeletons
from synth.camera import Intrinsics, crop_intrinsics, cube_box, project
from synth.shards import Split
from train.config import resolve
from train.data import prepare
from train.models import Para, Seq, patch_grid


def _cfgs(root: Path, *extra: str):
    where = [f"data={root}", "runs=unused"]
    return resolve("mouse", "para", "tiny", where), resolve("mouse", "seq", "tiny", [*where, *extra])


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    """24 mouse samples rendered at 128 px (the fast preset's crop size), finer than the tiny net's crops."""
    from synth.generate import Job, generate
    from synth.settings import settings_for

    root = tmp_path_factory.mktemp("fine")
    settings = settings_for(skeletons.load("mouse"), ["crop_px=128", "shard_size=24", "placement.yaw=90"])
    generate(Job("mouse", settings, "val", 24, root / "mouse" / "val"), workers=1, progress=False)
    return root


@pytest.fixture(scope="module")
def crops(rendered: Path):
    """(para's crops, seq's fine crops, seq's config) of the rendered samples."""
    para_cfg, seq_cfg = _cfgs(rendered)
    skel, folder = skeletons.load("mouse"), rendered / "mouse" / "val"
    return prepare(folder, skel, para_cfg), prepare(folder, skel, seq_cfg), seq_cfg


def _model(cfg, seed: int = 3) -> Seq:
    skel = skeletons.load("mouse")
    torch.manual_seed(seed)
    model = Seq(cfg, skel, 150.0, Para(cfg, skel, 150.0))
    for p in model.para.parameters():
        torch.nn.init.normal_(p, std=0.05)
    return model.eval()


def test_paras_pixels_are_the_fine_crops_block_centres(crops) -> None:
    """Para inside seq sees exactly the crop it was trained on: every 3rd pixel of seq's fine crop."""
    para, fine, cfg = crops
    assert cfg.seq.upsample == 3 and fine.images.shape[-1] == 3 * para.images.shape[-1]
    same = (fine.every(3).images == para.images).float().mean().item()
    assert same > 0.999, f"only {same:.4f} of para's pixels equal the fine crop's block centres"


def test_a_seq_patch_shows_more_of_the_frame_than_paras_crop(crops) -> None:
    """Over the same square of the object, the patch holds more distinct depth samples of the rendered
    frame than the global crop does (with upsample=1 it can hold no more than the global crop)."""
    para, fine, cfg = crops
    model = _model(cfg)
    half = cfg.seq.patch  # the patch spans +-patch of the crop's normalised coordinates around its anchor
    r = para.images.shape[-1]
    lo, hi = int(round((1 - half) * r / 2)), int(round((1 + half) * r / 2))
    ratios = []
    for i in range(len(para)):
        patch = model.patch_pixels(fine.images[i : i + 1], fine.centers[i : i + 1], torch.zeros(1, 3))[0, 0]
        glob = para.images[i, 0, lo:hi, lo:hi]
        n_patch, n_glob = len(torch.unique(patch[patch < 1])), len(torch.unique(glob[glob < 1]))
        if n_glob >= 20:
            ratios.append(n_patch / n_glob)
    assert len(ratios) >= 10
    # upsample=1 cannot exceed 1; 3x finer gives 1.3-1.8 per sample on these draws (median 1.45 since
    # maze draws through walls are drawn again, 1.5+ before: other samples)
    assert np.median(ratios) > 1.25, f"median distinct-sample ratio patch / global crop {np.median(ratios):.2f}"
    pitch_mm = 2 * cfg.seq.patch * 150.0 / 2 / cfg.seq.input_px  # patch side / its pixels
    assert pitch_mm < 150.0 / cfg.input_px


def test_the_root_stages_patch_is_centred_on_paras_root_estimate(crops, rendered: Path) -> None:
    """The root patch's centre, in fine-crop pixels, is para's root keypoint projected with the
    crop's own intrinsics (synth.camera), not the crop centre."""
    _, fine, cfg = crops
    model = _model(cfg)
    split = Split(rendered / "mouse" / "val")
    i = 0
    k = Intrinsics.from_array(split.batch(np.array([i]), keys=("intrinsics",))["intrinsics"][0])
    image, center = fine.images[i : i + 1], fine.centers[i : i + 1]
    with torch.no_grad():
        local = model.initial(image)
        root = model.keypoints(local)[0, 0]  # para's root estimate, normalised
        anchor = model.anchor(0, None, local[:, 0, :3, :] @ model.home_h[0], center)[0]
        grid = patch_grid(anchor[None], center, 150.0, cfg.seq.patch, cfg.seq.input_px)[0]
    assert torch.allclose(anchor, root, atol=1e-6)
    res = image.shape[-1]
    c = center[0].double().numpy()
    kc = crop_intrinsics(k, cube_box(k, c, 150.0), res)
    want = project(kc, c + root.double().numpy() * 75.0)  # crop pixels of para's root estimate
    got = ((grid.mean((0, 1)).double().numpy() + 1) * res - 1) / 2  # normalised -> pixel centres at integers
    assert np.abs(got - want).max() < 0.5, (got, want)
    assert np.abs(want - (res - 1) / 2).max() > 1.0  # the estimate is off centre, so the test can tell
