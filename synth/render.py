"""Labelled samples: draw, pose, place in an arena, render the region of interest at patch
resolution (and the full frame), add the camera's noise.

One :class:`SampleMaker` per worker process; it keeps its scene and renderer for every sample.
A block of candidates is drawn, posed in one FK batch, composed into camera-frame scenes and
rendered in one batch of views; candidates that fail a check are redrawn.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
import torch

from skeletons import Skeleton
from synth import arenas
from synth.arenas import CAMERA_CODES, STATUS, Shapes, TopArena
from synth.background import arm_and_clutter, floor_and_walls
from synth.camera import CropBox, Intrinsics, crop_from_frame, crop_intrinsics, cube_box, project
from synth.cameras import CAMERAS
from synth.noise import apply_noise, water_dropout
from synth.sampling import Draw, link_offset_scale, on_floor_rotation, pan_to_edge, sample_draw, sample_shape, snap_along
from synth.scene import DepthScene
from synth.settings import SynthSettings

DRAW_BLOCK = 64  # candidates drawn (posed in one FK batch, rendered in one batch of views) at a time
PLACE_TRIES = 20  # draws of a body through a wall made again before the candidate is given up (mazes: about half cross)
NEAR, FAR = 0.05, 20.0  # metres: the rasteriser's clip planes; the sensor's range is the noise model's
LEGACY = ("none", "cage", "tank", "arm")


def frame_intrinsics(s: SynthSettings) -> Intrinsics:
    c = s.camera
    return Intrinsics(c.fx, c.fy, c.cx, c.cy, c.width, c.height)


def to_mm16(depth_m: np.ndarray) -> np.ndarray:
    """Metres (0 = hole) -> uint16 millimetres, as depth cameras write them."""
    return np.clip(np.round(depth_m * 1000.0), 0, 65535).astype(np.uint16)


@dataclass(frozen=True)
class Sensor:
    """The camera of a frame: its name, intrinsics, noise model and working range."""

    name: str
    k: Intrinsics
    model: str
    range_m: tuple[float, float]

    @property
    def code(self) -> int:
        return CAMERA_CODES.index(self.name) if self.name in CAMERA_CODES else 0


def sensors(s: SynthSettings) -> list[Sensor]:
    """The cameras that ``frames.cameras`` names. ``auto``: for arenas the sidecar's, plus the
    Kinect v2 and RealSense presets unless the sidecar's camera is a light-field one; for the
    legacy backgrounds (none, cage, tank, arm) the sidecar's alone, the paper's setups."""
    names: list[str] = []
    for name in s.frames.cameras:
        if name == "auto":
            presets = s.background.kind == "arena" and s.noise.model != "light_field"
            names += ["sidecar"] + (["kinect2", "realsense-d435-848x480", "realsense-d435-1280x720"] if presets else [])
        else:
            names.append(name)
    out = []
    for name in dict.fromkeys(names):
        if name == "sidecar":
            out.append(Sensor("sidecar", frame_intrinsics(s), s.noise.model, tuple(s.noise.range)))
        else:
            c = CAMERAS[name]
            model = "none" if s.noise.model == "none" else c.sensor
            out.append(Sensor(c.name if c.name in CAMERA_CODES else name, c.intrinsics, model, c.range_m))
    return out


@dataclass
class Posed:
    """A draw posed in the camera frame: link poses (L, 4, 4) and keypoints (T, 3), metres."""

    draw: Draw
    links: np.ndarray
    keypoints: np.ndarray
    root: np.ndarray

    def shifted(self, d: np.ndarray) -> Posed:
        """The same pose moved by ``d`` (3,) in the camera frame."""
        links, root = self.links.copy(), self.root.copy()
        links[:, :3, 3] += d
        root[:3, 3] += d
        return Posed(replace(self.draw, target=self.draw.target + d), links, self.keypoints + d, root)


@dataclass
class Frame:
    """One frame composed in the camera frame, ready to render: the object (None: absent), its
    vertices (N, 3), the background, the crop centre (3,), the status and arena codes, and the
    water surface with arena <- camera (4, 4) when there is one."""

    sensor: Sensor
    posed: Posed | None
    vertices: np.ndarray | None
    shapes: Shapes
    center: np.ndarray
    status: int
    arena: int = 255
    water: tuple | None = None


@dataclass
class TopContext:
    """An arena seen from above by one camera pose (camera <- arena, (4, 4))."""

    arena: TopArena
    cam: np.ndarray

    def to_cam(self, p: np.ndarray) -> np.ndarray:
        return self.cam[:3, :3] @ p + self.cam[:3, 3]


class SampleMaker:
    """Turns a seeded generator into accepted, labelled samples for one skeleton and settings."""

    def __init__(self, skel: Skeleton, settings: SynthSettings):
        cv2.setNumThreads(1)  # small images: OpenCV's thread pool costs more than it gives, and workers share cores
        self.skel, self.s = skel, settings
        self.k = frame_intrinsics(settings)
        self.k.check(f"{skel.name} camera")
        self.scene = DepthScene(skel)
        self.kp_links = skel.keypoint_link_index()
        self.cube = settings.cube_mm / 1000.0
        self.sensors = sensors(settings)
        home = self.scene.object_vertices(self.scene.object_matrices(
            skel.fk_links_scaled(torch.zeros(1, len(skel.dof_names), dtype=torch.float64),
                                 torch.ones(1, len(skel.links.tree.parents), dtype=torch.float64))[0].numpy(), 1.0))
        centroid = skel.home.numpy().mean(0)
        self.reach = float(np.linalg.norm(home - centroid, axis=1).max())  # metres at scale 1
        kp = skel.home.numpy()
        leaves = {self.kp_links[t] for t in range(len(kp)) if t not in set(skel.parents)}
        owner = np.concatenate([np.repeat(g.members, len(g.vertices)) for g in self.scene.groups])
        self.trunk = np.array([self.scene.visuals[v].link not in leaves for v in owner])  # vertices off leaf links
        self.body = float(np.linalg.norm(kp[:, None] - kp[None], axis=-1).max()) or self.reach  # body length, m
        trunk = home[self.trunk] - centroid if self.trunk.any() else home - centroid
        # the trunk's footprint at scale 1 (m): ahead of the keypoints' centroid (+x, the skeleton's forward), behind, aside
        self.footprint = (float(trunk[:, 0].max()), float(-trunk[:, 0].min()), float(np.abs(trunk[:, 1]).max()))
        self.palm_side = _palm_side(skel)
        self.legacy = settings.background.kind in LEGACY
        for kind in settings.arena.kinds:
            if not self.legacy and arenas.FAMILY[kind] == "hand" and settings.camera.view != "front":
                raise ValueError(f"arena.kinds: {kind!r} is a hand scene, for a front-view camera; "
                                 f"{skel.name}'s camera.view is {settings.camera.view!r}")

    # --- posing ---------------------------------------------------------------------------------

    def pose(self, draws: list[Draw]) -> list[Posed]:
        """Batched FK of a block of draws, then placement of each keypoint centroid at its target."""
        q = torch.tensor(np.stack([d.q for d in draws]))
        offs = torch.tensor(link_offset_scale(self.skel, np.array([d.scale for d in draws]), np.stack([d.bones for d in draws])))
        with torch.no_grad():
            links = self.skel.fk_links_scaled(q, offs).numpy()
        centroids = links[:, self.kp_links][..., :3, 3].mean(1)  # (B, 3)
        out = []
        for d, lk, c in zip(draws, links, centroids, strict=True):
            root = np.eye(4)
            root[:3, :3] = d.rotation
            root[:3, 3] = d.target - d.rotation @ c
            cam = root @ lk
            out.append(Posed(d, cam, cam[self.kp_links, :3, 3], root))
        return out

    def vertices(self, p: Posed) -> np.ndarray:
        return self.scene.object_vertices(self.scene.object_matrices(p.links, p.draw.scale))

    # --- composing one frame --------------------------------------------------------------------

    def _status(self, rng: np.random.Generator) -> int:
        f = self.s.frames
        u = rng.random()
        for name, frac in (("absent", f.absent), ("partial", f.partial), ("touching", f.touching)):
            if u < frac:
                return STATUS[name]
            u -= frac
        return STATUS["ok"]

    def new_arena(self, rng: np.random.Generator) -> TopArena | str:
        """An arena of a kind drawn from ``arena.kinds``: built for top views, a name for hand scenes."""
        kind = str(self.s.arena.kinds[int(rng.integers(len(self.s.arena.kinds)))])
        if arenas.FAMILY[kind] == "hand":
            return kind
        return arenas.top_arena(rng, kind, self.s.arena.rodent, self.s.arena.tank, self.reach * self.s.scale[1])

    def top_context(self, rng: np.random.Generator, sensor: Sensor, arena: TopArena,
                    spot: np.ndarray | None = None) -> TopContext:
        """A camera pose over ``arena`` that keeps ``spot`` (x, y) in view with room for its crop."""
        if arenas.FAMILY[arena.kind] == "rodent":
            dist, tilt = self.s.arena.rodent.floor_distance, self.s.arena.rodent.tilt_deg
        else:
            dist, tilt = self.s.arena.tank.bottom_distance, self.s.arena.tank.tilt_deg
        lo = max(dist[0], sensor.range_m[0] + 0.15)  # the object stays beyond the sensor's near limit
        dist = (lo, max(dist[1], lo + 0.05))
        cam = arenas.camera_pose(rng, arena, dist, tilt)
        if spot is not None and not self._in_view(sensor.k, TopContext(arena, cam), spot):
            z = float(np.mean(dist))
            half = 0.3 * np.array([sensor.k.width / sensor.k.fx, sensor.k.height / sensor.k.fy]).min() * z
            cam = arenas.camera_pose(rng, arena, dist, tilt, look=spot + rng.uniform(-1, 1, 2) * half)
        return TopContext(arena, cam)

    def _in_view(self, k: Intrinsics, ctx: TopContext, xy: np.ndarray) -> bool:
        p = ctx.to_cam(np.array([*xy, float(ctx.arena.floor.height(xy))]))
        margin = 0.5 * self.s.crop_margin * k.fx * self.cube / max(p[2], 1e-3)
        u, v = project(k, p)
        return bool(p[2] > 0.05 and margin <= u <= k.width - 1 - margin and margin <= v <= k.height - 1 - margin)

    def top_draw(self, rng: np.random.Generator, sensor: Sensor, arena: TopArena, status: int,
                 shape: tuple[np.ndarray, float, np.ndarray]) -> tuple[Draw, TopContext, int, float]:
        """Where and how the object stands in a top-view arena: the draw, the camera, the wall it
        touches (-1: none) and its rearing angle (degrees)."""
        reach = self.reach * shape[1]
        wall = -1
        if status == STATUS["touching"] and len(arena.walls):
            xy, heading, wall = arenas.wall_spot(rng, arena, reach)
        else:
            xy, heading = arenas.sample_spot(rng, arena)
        rodent = arenas.FAMILY[arena.kind] == "rodent"
        r = self.s.arena.rodent
        rear = rng.uniform(*r.rear_deg) if rodent and rng.random() < r.rear else 0.0
        normal = arena.floor.normal(xy)
        rot = on_floor_rotation(rng, self.s.placement, normal, heading, rear)
        ctx = self.top_context(rng, sensor, arena, xy)
        floor = np.array([*xy, float(arena.floor.height(xy))])
        draw = Draw(shape[0], shape[1], shape[2], ctx.cam[:3, :3] @ rot, ctx.to_cam(floor + normal * 0.3 * reach))
        return draw, ctx, wall, rear

    def gap(self, rng: np.random.Generator, arena: TopArena) -> float:
        """Height of the object's lowest point above the floor (fish: above the bottom, under water)."""
        lo, hi = self.s.background.floor_gap
        if "water_level" in arena.meta:
            hi = min(hi, arena.meta["water_level"] - 2 * self.reach * 0.3)
        return rng.uniform(min(lo, hi), max(hi, lo)) if hi > 0 else 0.0

    def settle(self, rng: np.random.Generator, p: Posed, ctx: TopContext, wall: int,
               gap: float | None = None, rear: float = 0.0) -> tuple[Posed, np.ndarray]:
        """Drop the posed object onto the floor, ``gap`` above it (default: drawn) and, with
        ``wall`` >= 0, against that wall; returns it and its vertices. A rearing object (``rear``
        degrees) stands on its trunk: its leaf links (a mouse's tail) may dip under the floor."""
        arena = ctx.arena
        xy = np.linalg.solve(ctx.cam[:3, :3], p.draw.target - ctx.cam[:3, 3])[:2]
        floor = ctx.to_cam(np.array([*xy, float(arena.floor.height(xy))]))
        normal = ctx.cam[:3, :3] @ arena.floor.normal(xy)
        verts = self.vertices(p)
        gap = self.gap(rng, arena) if gap is None else gap
        d = snap_along(verts, floor, normal, gap)
        if rear > 0 and self.trunk.any():  # ease to the trunk's contact over the first 20 degrees
            x = min(rear / 20.0, 1.0)
            w = x * x * (3 - 2 * x)
            d = (1 - w) * d + w * snap_along(verts[self.trunk], floor, normal, gap)
        if wall >= 0:
            a = arena.walls[wall][0]
            face = ctx.to_cam(np.array([*a, 0.0]))
            n = ctx.cam[:3, :3] @ np.array([*arena.normals[wall], 0.0])
            d = d + snap_along(verts + d, face, n, rng.uniform(0.0, 0.003))
        return p.shifted(d), verts + d

    def frame_top(self, rng: np.random.Generator, sensor: Sensor, ctx: TopContext, p: Posed | None,
                  verts: np.ndarray | None, status: int, center: np.ndarray) -> Frame:
        """A top-view frame: the arena's shapes seen from ``ctx``, the object (or none)."""
        water = None if ctx.arena.water is None else (ctx.arena.water, np.linalg.inv(ctx.cam))
        return Frame(sensor, p, verts, arenas.transform(ctx.arena.shapes, ctx.cam), center, status,
                     arenas.KINDS.index(ctx.arena.kind), water)

    def pan(self, rng: np.random.Generator, f: Frame) -> Frame:
        """Move everything parallel to the image plane so the object sits across a frame edge."""
        d = pan_to_edge(rng, f.sensor.k, f.posed.keypoints if f.posed is not None else f.center[None])
        m = np.eye(4)
        m[:3, 3] = d
        water = None if f.water is None else (f.water[0], f.water[1] @ np.linalg.inv(m))
        return Frame(f.sensor, f.posed.shifted(d) if f.posed else None, None if f.vertices is None else f.vertices + d,
                     arenas.transform(f.shapes, m), f.center + d, f.status, f.arena, water)

    def compose(self, rng: np.random.Generator, sensor: Sensor, arena: TopArena | str | None,
                status: int) -> tuple[Draw | None, object]:
        """The draw of one candidate (None when absent) and what :meth:`finish` needs."""
        if isinstance(arena, TopArena):
            draw, ctx, wall, rear = self.top_draw(rng, sensor, arena, status, sample_shape(rng, self.skel, self.s))
            return (None if status == STATUS["absent"] else draw), (draw, ctx, wall, rear)
        draw = sample_draw(rng, self.skel, self.s, sensor.k)
        return (None if status == STATUS["absent"] else draw), (draw, None, -1, 0.0)

    def through_wall(self, ctx: TopContext, verts: np.ndarray) -> bool:
        """Whether a settled body's trunk (its tail left out) passes through a wall of the arena, or
        hangs beyond one: in a maze arm as narrow as the mouse is long, a pose drawn at random does so
        more often than not (more than half the draws in plus and Y mazes)."""
        return ctx.arena.crossing((verts[self.trunk] - ctx.cam[:3, 3]) @ ctx.cam[:3, :3])

    def finish(self, rng: np.random.Generator, sensor: Sensor, arena: TopArena | str | None, status: int,
               p: Posed | None, extra: tuple) -> Frame | None:
        """The frame of a posed candidate (or of none when absent): background around it, panned
        across an edge when ``partial``. A body through a wall (:meth:`through_wall`) is drawn again
        (pose, place, heading and camera), up to :data:`PLACE_TRIES` times, then given up (None)."""
        draw, ctx, wall, rear = extra
        if isinstance(arena, TopArena):
            verts = None
            if p is not None:
                p, verts = self.settle(rng, p, ctx, wall, rear=rear)
                for _ in range(PLACE_TRIES):  # drawn again with the same status: its share of frames stays as set
                    if not self.through_wall(ctx, verts):
                        break
                    draw, ctx, wall, rear = self.top_draw(rng, sensor, arena, status, sample_shape(rng, self.skel, self.s))
                    p, verts = self.settle(rng, self.pose([draw])[0], ctx, wall, rear=rear)
                else:
                    return None
            center = p.draw.target if p is not None else draw.target
            if status == STATUS["touching"] and not len(arena.walls):  # nothing to touch (a Barnes maze)
                status = STATUS["ok"]
            f = self.frame_top(rng, sensor, ctx, p, verts, status, center)
        else:
            verts = None if p is None else self.vertices(p)
            target = draw.target if p is None else p.draw.target
            f = Frame(sensor, p, verts, self.around(rng, arena, p, verts, target, status), target, status,
                      arenas.KINDS.index(arena) if isinstance(arena, str) else 255)
        return self.pan(rng, f) if status == STATUS["partial"] else f

    def around(self, rng: np.random.Generator, arena: str | None, p: Posed | None, verts: np.ndarray | None,
               target: np.ndarray, status: int) -> Shapes:
        """A hand scene of kind ``arena`` around ``target``, or the legacy background (``arena`` None)."""
        if isinstance(arena, str):
            side = None if p is None or self.palm_side is None else p.root[:3, :3] @ self.palm_side
            return arenas.hand_scene(rng, arena, self.s.arena.hand, self.s.background, target,
                                     None if p is None else p.links[0], 1.0 if p is None else p.draw.scale, verts, side,
                                     rest=status == STATUS["touching"])
        return {} if p is None else self.background(rng, p, verts)

    def background(self, rng: np.random.Generator, p: Posed, vertices: np.ndarray) -> dict[str, list[np.ndarray]]:
        """The legacy backgrounds (``background.kind`` cage, tank, arm or none)."""
        bg = self.s.background
        if bg.kind in ("cage", "tank"):
            up = p.root[:3, 2]  # the object's dorsal axis
            floor = float((vertices @ up).min()) - rng.uniform(*bg.floor_gap)
            return floor_and_walls(rng, bg, p.draw.target, up, floor)
        if bg.kind == "arm":
            return arm_and_clutter(rng, bg, p.links[0], p.draw.scale, p.draw.target)
        return {}

    # --- rendering and labels -------------------------------------------------------------------

    def crop_of(self, f: Frame) -> tuple[CropBox, Intrinsics]:
        box = cube_box(f.sensor.k, f.center, self.cube * self.s.crop_margin)
        return box, crop_intrinsics(f.sensor.k, box, self.s.crop_px)

    def render(self, frames: list[Frame], full: bool) -> list[dict[str, np.ndarray]]:
        """Clean crop (and full frame) depth and object masks of each frame, in one batch; with ``full``, also
        the object's pixel count drawn alone (:meth:`alone_px`). ``roi_render=false`` (the naive path, for
        benchmarks): the full frame only, cropped here."""
        empty = full and self.s.frames.background
        if not self.s.roi_render:
            out = [self._naive(f, r) for f, r in zip(frames, self._views(frames, crop=False, empty=empty), strict=True)]
        else:
            out = self._views(frames, crop=True, full=full, empty=empty)
        if full:  # how much of the object the scene hides: the object alone, a batch of its own (see _views)
            for r, px in zip(out, self.alone_px(frames), strict=True):
                r["alone_px"] = px
        return out

    def _naive(self, f: Frame, r: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        box, _ = self.crop_of(f)
        cut = lambda a: crop_from_frame(a, f.sensor.k, box, self.s.crop_px)  # noqa: E731
        return {**r, "crop": cut(r["full"]), "crop_mask": cut(r["full_mask"].astype(np.uint8)) > 0, "naive": True}

    def _views(self, frames: list[Frame], crop: bool = True, full: bool = True, empty: bool = False) -> list[dict[str, np.ndarray]]:
        """Per frame its crop and full frame, rendered in one batch; with ``empty``, also the full frame without
        the object (its background), in a second batch."""
        geos, views = [], []
        names = [n for n, on in (("crop", crop), ("full", full)) if on]
        for f in frames:
            for name in names:
                k = self.crop_of(f)[1] if name == "crop" else f.sensor.k
                views.append((len(geos), k, NEAR, FAR))
                geos.append(self.scene.geometry(f.vertices, f.shapes, k))
        out = iter(self.scene.render_many(geos, views))
        result = []
        for _ in frames:
            r = {}
            for name in names:
                r[name], r[f"{name}_mask"] = next(out)
            result.append(r)
        if empty:  # a batch of their own: the views above are drawn to the same pixels as without them
            geos = [self.scene.geometry(None, f.shapes, f.sensor.k) for f in frames]
            drawn = self.scene.render_many(geos, [(i, f.sensor.k, NEAR, FAR) for i, f in enumerate(frames)])
            for r, (depth, _) in zip(result, drawn, strict=True):
                r["empty"] = depth
        return result

    def alone_px(self, frames: list[Frame]) -> list[int]:
        """Per frame the object's pixels in its full frame with nothing else drawn (0 without the object)."""
        drawn = [i for i, f in enumerate(frames) if f.vertices is not None]
        geos = [self.scene.geometry(frames[i].vertices, {}, frames[i].sensor.k) for i in drawn]
        masks = self.scene.render_many(geos, [(j, frames[i].sensor.k, NEAR, FAR) for j, i in enumerate(drawn)]) if drawn else []
        out = [0] * len(frames)
        for i, (_, mask) in zip(drawn, masks, strict=True):
            out[i] = int(mask.sum())
        return out

    def visibility(self, depth: np.ndarray, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
        """A keypoint is visible when no rendered surface lies more than ``visible_tol_mm`` in front
        of it at its pixel (3 x 3 neighbourhood); keypoints off the image are not visible."""
        h, w = depth.shape
        pix = np.round(uv).astype(int)
        inside = (pix[:, 0] >= 0) & (pix[:, 0] < w) & (pix[:, 1] >= 0) & (pix[:, 1] < h)
        du, dv = np.meshgrid([-1, 0, 1], [-1, 0, 1])
        us = np.clip(pix[:, 0, None] + du.ravel(), 0, w - 1)
        vs = np.clip(pix[:, 1, None] + dv.ravel(), 0, h - 1)
        patch = depth[vs, us]  # (T, 9), edge pixels repeat like a clipped window
        ok = (patch == 0) | (patch >= (z - self.s.visible_tol_mm / 1000.0)[:, None])
        return inside & ok.any(1)

    def label(self, rng: np.random.Generator, f: Frame, r: dict[str, np.ndarray], strict: bool) -> dict[str, np.ndarray] | None:
        """Check, add noise and label one rendered frame; None when ``strict`` and it must be redrawn."""
        s, k = self.s, f.sensor.k
        box, kc = self.crop_of(f)
        px = s.crop_px / box.size
        outside = _outside_frame(k, box, s.crop_px)
        clean = np.where(outside, 0, r["crop"])
        obj = r["crop_mask"] & ~outside
        nan3 = np.full((self.skel.num_keypoints, 3), np.nan, np.float32)
        status = f.status
        if f.posed is not None:
            kp = f.posed.keypoints
            uv, uv_frame = project(kc, kp), project(k, kp)
            in_frame = (kp[:, 2] > 0.05) & np.all((uv_frame >= -0.5) & (uv_frame <= [k.width - 0.5, k.height - 0.5]), 1)
            vis = self.visibility(clean, uv, kp[:, 2]) & in_frame
            partial = not in_frame.all()
            if strict and (obj.mean() < s.min_fill or (status == STATUS["partial"]) != partial
                           or vis.mean() < (1 / len(vis) if partial else s.min_visible)):
                return None
            if not strict:
                status = STATUS["partial"] if partial else status
        elif strict and obj.any():
            return None
        if r.get("naive"):  # the sensor model on the whole frame, then the crop
            noisy = crop_from_frame(apply_noise(r["full"], k, s.noise, rng, 1.0, f.sensor.model, f.sensor.range_m), k, box, s.crop_px)
        else:
            noisy = apply_noise(clean, kc, s.noise, rng, px, f.sensor.model, f.sensor.range_m, box.u0 + 0.5 / px - 0.5)
        if f.water is not None:
            noisy[water_dropout(noisy, kc, f.water[0], f.water[1], px)] = 0
        present = f.posed is not None
        out = {
            "depth": to_mm16(np.where(outside, 0, noisy)),
            "keypoints": (1000.0 * kp).astype(np.float32) if present else nan3,
            "uv": uv.astype(np.float32) if present else nan3[:, :2],
            "uv_frame": uv_frame.astype(np.float32) if present else nan3[:, :2],
            "visible": vis.astype(np.uint8) if present else np.zeros(len(nan3), np.uint8),
            "q": f.posed.draw.q.astype(np.float32) if present else np.full(len(self.skel.dof_names), np.nan, np.float32),
            "root": f.posed.root.astype(np.float32) if present else np.full((4, 4), np.nan, np.float32),
            "scale": np.float32(f.posed.draw.scale if present else np.nan),
            "bones": f.posed.draw.bones.astype(np.float32) if present else np.full(len(nan3), np.nan, np.float32),
            "center": (1000.0 * f.center).astype(np.float32),
            "box": box.as_array().astype(np.float32),
            "intrinsics": kc.as_array(),
            "frame_intrinsics": k.as_array(),
            "present": np.uint8(present),
            "status": np.uint8(status),
            "arena": np.uint8(f.arena),
            "camera": np.uint8(f.sensor.code),
            "fill": np.float32((obj & (noisy > 0)).mean()),  # object pixels with depth, after the sensor
        }
        if "full" in r and (s.full_frame or s.sequence.frames > 0):
            full = apply_noise(r["full"], k, s.noise, rng, 1.0, f.sensor.model, f.sensor.range_m, 0.0)
            if f.water is not None:
                full[water_dropout(full, k, f.water[0], f.water[1], 1.0)] = 0
            out["full"] = to_mm16(full)
            out["object_px"] = np.int32(r["full_mask"].sum())  # the object's pixels in view ...
            out["object_px_alone"] = np.int32(r.get("alone_px", 0))  # ... and with nothing in front of it
        if "empty" in r:
            out["background"] = self.empty_view(rng, f, r["empty"])
        return out

    def empty_view(self, rng: np.random.Generator, f: Frame, clean: np.ndarray) -> np.ndarray:
        """The rendered view without the object (m) as the sensor records it (mm), with noise of its own: drawn
        from a child of ``rng``, so the frame's own draws are the same with or without it."""
        child = rng.spawn(1)[0]
        k = f.sensor.k
        depth = apply_noise(clean, k, self.s.noise, child, 1.0, f.sensor.model, f.sensor.range_m, 0.0)
        if f.water is not None:
            depth[water_dropout(depth, k, f.water[0], f.water[1], 1.0)] = 0
        return to_mm16(depth)

    # --- samples --------------------------------------------------------------------------------

    def samples(self, rng: np.random.Generator, n: int, max_tries: int = 50, shard: int | None = None) -> list[dict[str, np.ndarray]]:
        """``n`` accepted samples from ``rng``: the same list for the same generator state; full frames and
        sequences all by the camera of ``shard`` (:meth:`shard_sensor`)."""
        if self.s.sequence.frames > 0:
            from synth.sequence import sequences

            return sequences(self, rng, n, shard)
        full = self.s.full_frame
        shard_sensor = self.shard_sensor(rng, shard) if full else None
        out: list[dict[str, np.ndarray]] = []
        tried, arena, used = 0, None, 0
        while len(out) < n:
            cands = []
            for _ in range(min(DRAW_BLOCK, int(1.2 * (n - len(out))) + 2)):  # little waste on the last block
                if not self.legacy and (arena is None or used >= self.s.arena.reuse):
                    arena, used = self.new_arena(rng), 0
                used += 1
                sensor = shard_sensor or self.pick_sensor(rng)
                status = self._status(rng) if not self.legacy else STATUS["ok"]
                if status == STATUS["touching"] and arena == "room":  # nothing in a room to rest the hand on
                    status = STATUS["ok"]
                draw, extra = self.compose(rng, sensor, arena, status)
                cands.append((sensor, arena, status, draw, extra))
            drawn = [c[3] for c in cands if c[3] is not None]
            posed = iter(self.pose(drawn)) if drawn else iter(())
            frames = []
            for sensor, ar, status, draw, extra in cands:
                p = next(posed) if draw is not None else None
                if p is not None and not self._plausible(p, sensor.k, status):
                    continue
                f = self.finish(rng, sensor, ar, status, p, extra)
                if f is not None:
                    frames.append(f)
            for f, r in zip(frames, self.render(frames, full) if frames else [], strict=True):
                tried += 1
                sample = self.label(rng, f, r, strict=True)
                if sample is not None:
                    out.append(sample)
                    if len(out) == n:
                        break
            tried += len(cands) - len(frames)
            if tried > max_tries * max(n, 8) and len(out) < n:
                raise RuntimeError(f"{self.skel.urdf_path}: only {len(out)} of {tried} draws were usable "
                                   "(object out of view, too small or occluded); check camera.distance and cube_mm")
        return out

    def pick_sensor(self, rng: np.random.Generator) -> Sensor:
        """One of the cameras (no draw when there is only one)."""
        return self.sensors[int(rng.integers(len(self.sensors)))] if len(self.sensors) > 1 else self.sensors[0]

    def shard_sensor(self, rng: np.random.Generator, shard: int | None) -> Sensor:
        """The camera of a shard of full frames (one frame size a shard): the cameras in turn by shard index,
        so that every camera has its share of a split's shards (a draw per shard left the mouse's 2-shard
        test_full without the Kinect v2 and the 1280 x 720 RealSense); a draw without an index."""
        return self.pick_sensor(rng) if shard is None else self.sensors[shard % len(self.sensors)]

    def _plausible(self, p: Posed, k: Intrinsics, status: int) -> bool:
        """Cheap check before rendering: in front of the camera (and, unless partial, in the frame)."""
        if np.any(p.keypoints[:, 2] <= 0.05):
            return False
        if status == STATUS["partial"] or not self.legacy:
            return True
        uv = project(k, p.keypoints)
        return not np.any((uv < 0) | (uv > [k.width - 1, k.height - 1]))


def _outside_frame(k: Intrinsics, box: CropBox, res: int) -> np.ndarray:
    """(res, res) bool: crop pixels whose centres fall outside the full frame (a crop of the frame
    has nothing there)."""
    s = res / box.size
    c = (np.arange(res) + 0.5) / s - 0.5
    u, v = box.u0 + c, box.v0 + c
    return ((u < -0.5) | (u >= k.width - 0.5))[None, :] | ((v < -0.5) | (v >= k.height - 0.5))[:, None]


def _palm_side(skel: Skeleton) -> np.ndarray | None:
    """Root-link-frame unit vector towards which the fingers curl (where a held object sits), from
    FK at home and with every ``_flex`` joint bent; None when the skeleton has none."""
    flex = [i for i, n in enumerate(skel.dof_names) if n.endswith("_flex")]
    if not flex:
        return None
    q = torch.zeros(2, len(skel.dof_names), dtype=torch.float64)
    lim = skel.limits.to(torch.float64)
    q[1, flex] = 0.5 * lim[flex, 1]
    with torch.no_grad():
        links = skel.fk_links_scaled(q, torch.ones(2, len(skel.links.tree.parents), dtype=torch.float64)).numpy()
    tips = links[:, skel.keypoint_link_index(), :3, 3]
    move = (tips[1] - tips[0]).mean(0)
    move -= move @ np.array([0, 1.0, 0]) * np.array([0, 1.0, 0])  # along the fingers does not count
    n = np.linalg.norm(move)
    return None if n < 1e-6 else move / n
