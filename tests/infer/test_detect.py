"""Detection on full frames against analytic oracles: ray-cast arenas (a tilted floor, walls whose
tops are nearer the camera, a table outside, an ellipsoid mouse lying or rearing), pyrender frames,
the skeleton's reach against sampled poses, the background median, and the confidence."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import skeletons
from infer.detect import Target, build_background, detect, tilt_cos
from infer.reach import posed_points, reach
from synth.camera import Intrinsics

KINECT2 = Intrinsics(365.5, 365.5, 254.9, 205.4, 512, 424)
PRIMESENSE = Intrinsics(570.3, 570.3, 320.0, 240.0, 640, 480)


@dataclass
class Scene:
    """Shapes in a floor frame (origin on the floor below the camera axis, z up to the camera):
    boxes (centre, half sizes, yaw) and ellipsoids (centre, semi-axes, rotation); mm."""

    distance: float  # camera to floor along the optical axis
    tilt_deg: float  # floor normal's angle to the optical axis
    boxes: list[tuple[np.ndarray, np.ndarray, float]] = field(default_factory=list)
    ellipsoids: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera-from-floor rotation (3, 3) and the floor origin (3,) in the camera frame."""
        a = np.radians(self.tilt_deg)
        up = np.array([0.0, np.sin(a), -np.cos(a)])  # towards the camera
        ex = np.array([1.0, 0.0, 0.0])
        return np.stack([ex, np.cross(up, ex), up], 1), np.array([0.0, 0.0, self.distance])

    def to_camera(self, p: np.ndarray) -> np.ndarray:
        r, o = self.frame()
        return p @ r.T + o

    def render(self, k: Intrinsics) -> np.ndarray:
        """Depth (H, W) float32 mm: the nearest hit along each pixel's ray (floor everywhere)."""
        r, o = self.frame()
        v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
        rays = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], -1).reshape(-1, 3) @ r  # floor frame
        origin = -o @ r  # the camera in the floor frame
        t = np.where(rays[:, 2] < 0, -origin[2] / np.minimum(rays[:, 2], -1e-12), np.inf)
        for c, half, yaw in self.boxes:
            rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
            t = np.minimum(t, _slab_hit((origin - c) @ rot, rays @ rot, half))
        for c, axes, rot in self.ellipsoids:
            t = np.minimum(t, _sphere_hit(((origin - c) @ rot) / axes, (rays @ rot) / axes))
        return np.where(np.isfinite(t), t, 0).reshape(k.height, k.width).astype(np.float32)  # rays have z = 1


def _slab_hit(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    near = np.nanmax(np.minimum(t1, t2), 1)
    far = np.nanmin(np.maximum(t1, t2), 1)
    return np.where((near <= far) & (near > 0), near, np.inf)


def _sphere_hit(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    a, b, c = (d * d).sum(1), 2 * (o * d).sum(1), (o * o).sum() - 1
    disc = b * b - 4 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    return np.where((disc > 0) & (t > 0), t, np.inf)


def square_arena(distance: float, wall_mm: float, side: float = 420.0, tilt: float = 6.0, table: bool = True) -> Scene:
    """A square open field (walls 12 mm thick, ``wall_mm`` high) and a table top 150 mm up outside it."""
    s = Scene(distance, tilt)
    h = side / 2
    for c, half in (((h, 0), (6, h + 6)), ((-h, 0), (6, h + 6)), ((0, h), (h + 6, 6)), ((0, -h), (h + 6, 6))):
        s.boxes.append((np.array([c[0], c[1], wall_mm / 2]), np.array([half[0], half[1], wall_mm / 2]), 0.0))
    if table:  # a table, and a mouse-sized box on the floor outside the arena
        s.boxes.append((np.array([h + 180.0, 60.0, 75.0]), np.array([120.0, 150.0, 75.0]), 0.0))
        s.boxes.append((np.array([-h - 150.0, 40.0, 15.0]), np.array([45.0, 18.0, 15.0]), 0.4))
    return s


def mouse_pose(rearing: bool, at: tuple[float, float] = (40.0, -30.0), heading: float = 0.5
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """An ellipsoid mouse (semi-axes 50, 16, 14 mm) 1 mm above the floor, lying or rearing at 70
    degrees (head ~90 mm up): centre, semi-axes, rotation, and 5 keypoints along its spine (floor frame, mm)."""
    pitch = np.radians(70 if rearing else 0)
    yaw = np.array([[np.cos(heading), -np.sin(heading), 0], [np.sin(heading), np.cos(heading), 0], [0, 0, 1]])
    up = np.array([[np.cos(pitch), 0, -np.sin(pitch)], [0, 1, 0], [np.sin(pitch), 0, np.cos(pitch)]])
    rot = yaw @ up
    axes = np.array([50.0, 16.0, 14.0])
    c = np.array([at[0], at[1], np.sqrt(((rot[2] * axes) ** 2).sum()) + 1.0])
    return c, axes, rot, c + np.linspace(45, -45, 5)[:, None] * rot[:, 0]


def with_mouse(s: Scene, rearing: bool, **kw) -> tuple[Scene, np.ndarray, np.ndarray]:
    """The scene with a mouse; its keypoints (5, 3) in the camera frame and their heights (5,) mm."""
    c, axes, rot, spine = mouse_pose(rearing, **kw)
    s.ellipsoids.append((c, axes, rot))
    return s, s.to_camera(spine), spine[:, 2]


@pytest.fixture(scope="module")
def mouse_target() -> Target:
    return Target.of(skeletons.load("mouse"), 150.0)


def test_an_empty_arena_is_not_found_with_a_reason(mouse_target: Target) -> None:
    for k, dist, wall in ((KINECT2, 800.0, 300.0), (PRIMESENSE, 650.0, 150.0)):
        det = detect(square_arena(dist, wall).render(k), k, mouse_target)
        assert not det.found and det.reason, det
        assert det.plane is not None and abs(-det.plane[1] - dist * np.cos(np.radians(6))) < 10  # the arena floor


@pytest.mark.parametrize("wall_mm", [100.0, 150.0, 400.0])
def test_wall_tops_are_not_the_mouse_and_the_mouse_is_found(mouse_target: Target, wall_mm: float) -> None:
    scene, kps, _ = with_mouse(square_arena(700.0, wall_mm), rearing=False, at=(150.0, 150.0))  # beside a corner
    det = detect(scene.render(KINECT2), KINECT2, mouse_target)
    assert det.found, det.reason
    assert np.linalg.norm(det.center - kps.mean(0)) < 10  # mm, against the true keypoint centroid


def test_a_mouse_sized_box_outside_the_arena_is_not_the_mouse(mouse_target: Target) -> None:
    """The box stands on the same floor as the arena's, beyond its 100 mm walls, in view."""
    det = detect(square_arena(700.0, 100.0).render(KINECT2), KINECT2, mouse_target)
    assert not det.found and det.reason, det.reason
    scene, kps, _ = with_mouse(square_arena(700.0, 100.0), rearing=False)
    det = detect(scene.render(KINECT2), KINECT2, mouse_target)
    assert det.found and np.linalg.norm(det.center - kps.mean(0)) < 10, det


@pytest.mark.parametrize("k", [KINECT2, PRIMESENSE], ids=["kinect2", "primesense"])
def test_a_rearing_mouse_is_found(mouse_target: Target, k: Intrinsics) -> None:
    scene, kps, heights = with_mouse(square_arena(750.0, 200.0), rearing=True)
    assert heights.max() > 85  # the head: above the old presets' 60 mm band
    det = detect(scene.render(k), k, mouse_target)
    assert det.found, det.reason
    assert np.linalg.norm(det.center - kps.mean(0)) < 30  # mm: from above, only its top is seen (its spine is ~40 mm below)


def test_background_median_is_numpy_s_median_of_the_non_zero_values() -> None:
    rng = np.random.default_rng(0)
    frames = rng.integers(600, 900, (9, 24, 32)).astype(np.uint16)
    frames[rng.random(frames.shape) < 0.3] = 0
    frames[:, 0, 0] = 0  # never any depth
    frames[1:, 1, 1] = 0  # depth once
    bg = build_background(frames)
    oracle = np.zeros(bg.shape)
    for v, u in np.ndindex(bg.shape):
        vals = frames[:, v, u][frames[:, v, u] > 0]
        oracle[v, u] = np.median(vals) if len(vals) else 0
    assert bg.dtype == np.float32 and np.array_equal(bg, oracle.astype(np.float32))
    assert bg[0, 0] == 0 and bg[1, 1] == frames[0, 1, 1]
    with pytest.raises(ValueError, match="expected frames"):
        build_background(frames[0])
    q8 = build_background(frames, quantile=0.8)
    for v, u in np.ndindex(bg.shape):
        vals = frames[:, v, u][frames[:, v, u] > 0]
        oracle[v, u] = np.quantile(vals, 0.8) if len(vals) else 0
    assert np.allclose(q8, oracle, atol=1e-3)


def test_tilt_is_the_cross_product_of_the_point_cloud_s_tangents() -> None:
    """tilt_cos from depth alone against np.cross of np.gradient of the back-projected points."""
    rng = np.random.default_rng(0)
    k = Intrinsics(300.0, 310.0, 24.5, 19.5, 50, 40)
    z = 600 + 3 * rng.standard_normal((40, 50))
    v, u = np.mgrid[0:40, 0:50].astype(np.float64)
    pts = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], -1)
    normal = np.array([0.1, -0.2, -0.97]) / np.linalg.norm([0.1, -0.2, -0.97])
    n = np.cross(np.gradient(pts, axis=1), np.gradient(pts, axis=0))
    oracle = np.abs(n @ normal) / np.linalg.norm(n, axis=-1)
    assert 0.1 < (oracle > np.cos(np.radians(70))).mean() < 0.9  # both kinds of pixel present
    assert np.allclose(tilt_cos(z, k, normal), oracle, atol=1e-4)  # the frame's edges included (one-sided)


def test_reach_bounds_sampled_poses_and_a_rearing_mouse() -> None:
    """The height band's top is above every sampled synth pose's highest point over its lowest
    (synth puts the floor under the lowest point), and close to the highest (not loose)."""
    from synth.sampling import sample_draw
    from synth.settings import settings_for

    skel = skeletons.load("mouse")
    r = reach(skel)
    s = settings_for(skel)
    rng = np.random.default_rng(1)
    k = Intrinsics(570.3, 570.3, 320.0, 240.0, 640, 480)
    draws = [sample_draw(rng, skel, s, k) for _ in range(400)]
    tops = []
    for scale in (min(s.scale), max(s.scale)):
        pts, _, _ = posed_points(skel, np.stack([d.q for d in draws]), scale, 1.0)
        tops.append(1000 * (pts[..., 2].max(1) - pts[..., 2].min(1)))
    tops = np.concatenate(tops)
    assert tops.max() <= r.height and r.height < 2.0 * tops.max(), (tops.max(), r.height)
    assert r.height > 90  # a rearing mouse's head: above the 60 mm band of the old presets
    assert 100 < r.length < 300 and 15 < r.width < 40 and r.area[0] < 3000 < r.area[1]


def test_background_ignores_what_does_not_move(mouse_target: Target) -> None:
    """A mouse-sized box inside the arena (a feeder) is in every frame: with the median of noisy
    empty frames as background only the mouse remains; without a mouse nothing is found."""
    rng = np.random.default_rng(0)
    arena = square_arena(700.0, 150.0)
    arena.boxes.append((np.array([-120.0, 100.0, 15.0]), np.array([45.0, 18.0, 15.0]), 0.3))
    empty = arena.render(KINECT2)
    frames = np.round(empty + rng.normal(0, 1.5, (15, *empty.shape)) * (empty > 0)).astype(np.uint16)
    background = build_background(frames)
    assert np.abs(background - empty)[empty > 0].mean() < 1.0
    scene, kps, _ = with_mouse(arena, rearing=False, at=(80.0, -60.0))
    depth = scene.render(KINECT2)
    det = detect(depth, KINECT2, mouse_target, background)
    assert det.found and np.linalg.norm(det.center - kps.mean(0)) < 10, det
    none = detect(frames[0], KINECT2, mouse_target, background)
    assert not none.found and "background" in none.reason, none


def test_rendered_mice_are_found_near_their_keypoint_centroid(tiny_data: Path, mouse_target: Target) -> None:
    """pyrender frames with sensor noise (synth's cage floor and walls, tiny_data's test_full)."""
    from synth.shards import Split

    split = Split(tiny_data / "mouse" / "test_full")
    cam = split.manifest["settings"]["camera"]
    k = Intrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["width"], cam["height"])
    errors = []
    for i in range(len(split)):
        det = detect(split[i]["full"], k, mouse_target)
        assert det.found, det.reason
        errors.append(np.linalg.norm(det.center - split[i]["keypoints"].mean(0)))
    assert np.mean(errors) < 10 and np.max(errors) < 20, errors  # mm


@pytest.fixture(scope="module")
def para(tiny_data: Path, tmp_path_factory) -> Path:
    from train.config import resolve
    from train.loop import train

    root = tmp_path_factory.mktemp("runs")
    train(resolve("mouse", "para", "tiny", [f"data={tiny_data}", f"runs={root}", "steps=150", "eval_every=150"]), progress=False)
    return root / "mouse" / "para-tiny"


def test_confidence_is_lower_around_a_wall_top_than_around_the_mouse(para: Path) -> None:
    from infer.estimator import PoseEstimator

    est = PoseEstimator.load(para)
    scene, kps, _ = with_mouse(square_arena(650.0, 100.0, table=False), rearing=False, at=(-60.0, 40.0))
    depth = scene.render(PRIMESENSE)
    mouse = est.estimate(depth, PRIMESENSE)
    assert mouse.found and np.linalg.norm(mouse.keypoints.mean(0) - kps.mean(0)) < 30, mouse
    wall_top = scene.to_camera(np.array([[216.0, 20.0, 100.0]]))[0]  # on the top of the +x wall
    wall = est.estimate(depth, PRIMESENSE, at=wall_top)
    assert wall.found and np.linalg.norm(wall.center - wall_top) < 80  # the crop is cut there
    assert wall.confidence < 0.5 * mouse.confidence, (wall.confidence, mouse.confidence)


def test_cross_rows_gives_numpys_cross_products_bit_for_bit() -> None:
    """RANSAC's written-out cross products: the same planes as np.cross would give, to the last bit."""
    from infer.detect import cross_rows

    rng = np.random.default_rng(5)
    for dtype in (np.float32, np.float64):
        u, v = (rng.normal(0, 300, (257, 3)).astype(dtype) for _ in range(2))
        got = cross_rows(u, v)
        assert got.dtype == dtype and np.array_equal(got, np.cross(u, v))
