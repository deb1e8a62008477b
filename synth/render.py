"""Labelled samples: draw, pose, render the region of interest at patch resolution, add noise.

One :class:`SampleMaker` per worker process; it keeps its scene and renderer for every sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from skeletons import Skeleton
from synth.background import arm_and_clutter, floor_and_walls
from synth.camera import Intrinsics, crop_from_frame, crop_intrinsics, cube_box, project
from synth.noise import apply_noise
from synth.sampling import Draw, link_offset_scale, sample_draw
from synth.scene import DepthScene
from synth.settings import SynthSettings

DRAW_BLOCK = 64  # candidates drawn (and posed in one FK batch) at a time


def frame_intrinsics(s: SynthSettings) -> Intrinsics:
    c = s.camera
    return Intrinsics(c.fx, c.fy, c.cx, c.cy, c.width, c.height)


def to_mm16(depth_m: np.ndarray) -> np.ndarray:
    """Metres (0 = hole) -> uint16 millimetres, as depth cameras write them."""
    return np.clip(np.round(depth_m * 1000.0), 0, 65535).astype(np.uint16)


@dataclass
class Posed:
    """A draw posed in the camera frame: link poses (L, 4, 4) and keypoints (T, 3), metres."""

    draw: Draw
    links: np.ndarray
    keypoints: np.ndarray
    root: np.ndarray


class SampleMaker:
    """Turns a seeded generator into accepted, labelled samples for one skeleton and settings."""

    def __init__(self, skel: Skeleton, settings: SynthSettings):
        self.skel, self.s = skel, settings
        self.k = frame_intrinsics(settings)
        self.k.check(f"{skel.name} camera")
        self.scene = DepthScene(skel)
        self.kp_links = skel.keypoint_link_index()
        self.cube = settings.cube_mm / 1000.0

    def pose(self, draws: list[Draw]) -> list[Posed]:
        """Batched FK of a block of draws, then placement of each keypoint centroid at its target."""
        q = torch.tensor(np.stack([d.q for d in draws]))
        offs = torch.tensor(link_offset_scale(self.skel, np.array([d.scale for d in draws]), np.stack([d.bones for d in draws])))
        with torch.no_grad():
            links = self.skel.fk_links_scaled(q, offs).numpy()
        out = []
        for d, lk in zip(draws, links, strict=True):
            centroid = lk[self.kp_links, :3, 3].mean(0)
            root = np.eye(4)
            root[:3, :3] = d.rotation
            root[:3, 3] = d.target - d.rotation @ centroid
            cam = root @ lk
            out.append(Posed(d, cam, cam[self.kp_links, :3, 3], root))
        return out

    def background(self, rng: np.random.Generator, p: Posed, vertices: np.ndarray) -> dict[str, list[np.ndarray]]:
        bg = self.s.background
        if bg.kind in ("cage", "tank"):
            up = p.root[:3, 2]  # the object's dorsal axis
            floor = float((vertices @ up).min()) - rng.uniform(*bg.floor_gap)
            return floor_and_walls(rng, bg, p.draw.target, up, floor)
        if bg.kind == "arm":
            return arm_and_clutter(rng, bg, p.links[0], p.draw.scale, p.draw.target)
        if bg.kind != "none":
            raise ValueError(f"background.kind is {bg.kind!r}, expected cage, tank, arm or none")
        return {}

    def visibility(self, depth: np.ndarray, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
        """A keypoint is visible when no rendered surface lies more than ``visible_tol_mm`` in front
        of it at its pixel (3 x 3 neighbourhood); keypoints off the image are not visible."""
        h, w = depth.shape
        tol = self.s.visible_tol_mm / 1000.0
        vis = np.zeros(len(z), bool)
        for t, ((u, v), zt) in enumerate(zip(np.round(uv).astype(int), z, strict=True)):
            if not (0 <= u < w and 0 <= v < h):
                continue
            patch = depth[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
            vis[t] = bool(np.any((patch == 0) | (patch >= zt - tol)))
        return vis

    def render_one(self, rng: np.random.Generator, p: Posed) -> dict[str, np.ndarray] | None:
        """Render, check and label one posed draw; None when it must be redrawn."""
        s, k = self.s, self.k
        uv_frame = project(k, p.keypoints)
        if np.any(p.keypoints[:, 2] <= 0.05) or np.any((uv_frame < 0) | (uv_frame > [k.width - 1, k.height - 1])):
            return None  # out of view
        verts = self.scene.object_vertices(self.scene.object_matrices(p.links, p.draw.scale))
        bg = self.background(rng, p, verts)
        center = p.draw.target
        box = cube_box(k, center, self.cube * s.crop_margin)
        kc = crop_intrinsics(k, box, s.crop_px)
        near, far = max(0.02, center[2] - self.cube * 2), center[2] + max(1.5, 3 * self.cube)
        if s.roi_render:
            clean = self.scene.render(kc, verts, bg, near, far)
        else:  # the naive path: the sensor's whole frame, then the crop
            frame = self.scene.render(k, verts, bg, near, far)
            clean = crop_from_frame(frame, k, box, s.crop_px)
        uv = project(kc, p.keypoints)
        vis = self.visibility(clean, uv, p.keypoints[:, 2])
        near_obj = np.abs(clean - center[2]) < self.cube / 2
        if vis.mean() < s.min_visible or near_obj.mean() < s.min_fill:
            return None  # occluded or too small
        if s.roi_render:
            noisy = apply_noise(clean, kc, s.noise, rng, s.crop_px / box.size)
        else:
            noisy = crop_from_frame(apply_noise(frame, k, s.noise, rng, 1.0), k, box, s.crop_px)
        out = {
            "depth": to_mm16(noisy),
            "keypoints": (1000.0 * p.keypoints).astype(np.float32),
            "uv": uv.astype(np.float32),
            "uv_frame": uv_frame.astype(np.float32),
            "visible": vis.astype(np.uint8),
            "q": p.draw.q.astype(np.float32),
            "root": p.root.astype(np.float32),
            "scale": np.float32(p.draw.scale),
            "bones": p.draw.bones.astype(np.float32),
            "center": (1000.0 * center).astype(np.float32),
            "box": box.as_array().astype(np.float32),
            "intrinsics": kc.as_array(),
        }
        if s.full_frame:
            full = self.scene.render(k, verts, bg, max(0.02, center[2] - 1.0), center[2] + 3.0)
            out["full"] = to_mm16(apply_noise(full, k, s.noise, rng, 1.0))
        return out

    def samples(self, rng: np.random.Generator, n: int, max_tries: int = 50) -> list[dict[str, np.ndarray]]:
        """``n`` accepted samples from ``rng``: the same list for the same generator state."""
        out: list[dict[str, np.ndarray]] = []
        tried = 0
        while len(out) < n:
            draws = [sample_draw(rng, self.skel, self.s, self.k) for _ in range(DRAW_BLOCK)]
            for p in self.pose(draws):
                tried += 1
                sample = self.render_one(rng, p)
                if sample is not None:
                    out.append(sample)
                    if len(out) == n:
                        break
            if tried > max_tries * max(n, DRAW_BLOCK) and len(out) < n:
                raise RuntimeError(f"{self.skel.urdf_path}: only {len(out)} of {tried} draws were usable "
                                   "(object out of view, too small or occluded); check camera.distance and cube_mm")
        return out
