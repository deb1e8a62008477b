"""Labels agree with the rendered image: an analytic ray-ellipsoid oracle on the posed visuals."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import skeletons
from synth.camera import Intrinsics
from synth.generate import shard_rng
from synth.render import SampleMaker
from synth.sampling import link_offset_scale
from synth.settings import settings_for


def _first_hits(matrices: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """Depth of the first hit of rays (N, 3) (z = 1) on ellipsoids ``A s + t, |s| = 1``; inf: miss."""
    best = np.full(len(rays), np.inf)
    for m in matrices:
        inv = np.linalg.inv(m[:3, :3])
        d, o = rays @ inv.T, inv @ m[:3, 3]
        a, b, c = (d * d).sum(1), d @ o, o @ o
        disc = b * b - a * (c - 1)
        lam = np.where(disc >= 0, (b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
        best = np.minimum(best, np.where(lam > 0, lam, np.inf))
    return best


def _links(skel: skeletons.Skeleton, s: dict[str, np.ndarray]) -> np.ndarray:
    """Link poses (L, 4, 4) in the camera frame from a sample's stored shape, pose and root."""
    offs = torch.tensor(link_offset_scale(skel, np.array(s["scale"], float), s["bones"].astype(float)))
    f64 = lambda a: torch.tensor(a, dtype=torch.float64)  # noqa: E731
    return skel.fk_links_scaled(f64(s["q"]), offs, f64(s["root"])).numpy()


@pytest.fixture(scope="module", params=["mouse", "hand"])
def clean_samples(request):
    skel = skeletons.load(request.param)
    settings = settings_for(skel, ["noise.model=none", "background.kind=none", "crop_px=96"])
    maker = SampleMaker(skel, settings)
    return skel, settings, maker, maker.samples(shard_rng(0, "labels", 0), 24)


def test_stored_parameters_reproduce_keypoints(clean_samples) -> None:
    skel, _, _, samples = clean_samples
    for s in samples:
        kp = 1000 * _links(skel, s)[skel.keypoint_link_index(), :3, 3]
        assert np.abs(kp - s["keypoints"]).max() < 0.05  # mm; parameters are stored as float32


def test_keypoints_project_onto_the_rendered_object_at_the_right_depth(clean_samples) -> None:
    skel, settings, maker, samples = clean_samples
    tol = settings.visible_tol_mm
    agree = total = 0
    for s in samples:
        k = Intrinsics.from_array(s["intrinsics"])
        mats = maker.scene.object_matrices(_links(skel, s), float(s["scale"]))
        pix = np.round(s["uv"]).astype(int)
        inside = (pix >= 0).all(1) & (pix < k.width).all(1)
        assert inside.all(), "every keypoint of an accepted sample lies in its crop"
        rays = np.stack([(pix[:, 0] - k.cx) / k.fx, (pix[:, 1] - k.cy) / k.fy, np.ones(len(pix))], 1)
        hit_mm = 1000 * _first_hits(mats, rays)
        rendered = s["depth"][pix[:, 1], pix[:, 0]].astype(float)
        both = np.isfinite(hit_mm) & (rendered > 0)
        assert (np.isfinite(hit_mm) == (rendered > 0)).mean() >= 0.9
        assert np.abs(rendered[both] - hit_mm[both]).max() < 1.5  # mm: facets, quantisation to 1 mm
        z = s["keypoints"][:, 2]
        for t in range(len(z)):
            if s["visible"][t]:  # onto or next to the silhouette, no surface far in front of it
                patch = s["depth"][max(pix[t, 1] - 2, 0): pix[t, 1] + 3, max(pix[t, 0] - 2, 0): pix[t, 0] + 3]
                assert (patch > 0).any()
            else:  # behind rendered surface
                assert 0 < rendered[t] < z[t] - tol
        oracle_visible = ~(hit_mm < z - tol)
        agree += int((oracle_visible == s["visible"].astype(bool)).sum())
        total += len(z)
    assert agree / total >= 0.95  # labels use a 3 x 3 neighbourhood, the oracle one ray


def test_hand_samples_include_self_occlusion(clean_samples) -> None:
    skel, _, _, samples = clean_samples
    if skel.name == "hand":
        assert np.mean([1 - s["visible"].mean() for s in samples]) > 0.02
