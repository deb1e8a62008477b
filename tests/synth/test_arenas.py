"""Arenas against analytic depths, frames with and without the object, held-out kinds, statuses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import skeletons
from synth import arenas
from synth.arenas import KINDS, STATUS
from synth.camera import Intrinsics, project
from synth.generate import shard_rng
from synth.render import SampleMaker
from synth.scene import DepthScene
from synth.sequence import top_motion, top_sequence
from synth.settings import Rodent, settings_for

K = Intrinsics(365.5, 365.5, 256.0, 212.0, 512, 424)  # Kinect v2 sized, principal point on a pixel centre
SMALL = ["crop_px=32", "frames.cameras=[kinect2]"]


@pytest.fixture(scope="module")
def scene() -> DepthScene:
    return DepthScene(skeletons.load("mouse"))


@pytest.mark.parametrize("tilt", [0.0, 8.0])
def test_open_field_floor_and_wall_tops_are_analytic(scene: DepthScene, tilt: float) -> None:
    """The floor at the principal point lies at the drawn distance; a wall top lies at the camera-frame
    depth of its top face (camera height minus wall height when looking straight down), nearer than
    the floor."""
    rng = np.random.default_rng(1)
    r = Rodent(bowl=0.0, slope=0.0, wall_height=(0.25, 0.25), wall_thickness=(0.02, 0.02))
    arena = arenas.open_square(rng, r, reach=0.05)
    cam = arenas.camera_pose(rng, arena, (0.8, 0.8), tilt, look=np.zeros(2))
    assert np.degrees(np.arccos(-cam[2, 2])) == pytest.approx(tilt, abs=tilt / 2 + 1e-6)  # optical axis vs down
    depth = scene.render(K, None, arenas.transform(arena.shapes, cam), 0.05, 20.0)
    assert depth[212, 256] == pytest.approx(0.8, abs=1e-4)
    (x0, y0), (x1, _) = arena.walls[0]  # the first wall's inner face, its top face just outside it
    top = np.array([(x0 + x1) / 2, y0 - 0.01, 0.25])
    p = cam[:3, :3] @ top + cam[:3, 3]
    u, v = np.round(project(K, p)).astype(int)
    assert depth[v, u] == pytest.approx(p[2], abs=2e-4)
    if tilt == 0:
        assert depth[v, u] == pytest.approx(0.8 - 0.25, abs=2e-4)
    assert depth[v, u] < depth[212, 256] - 0.2


def test_a_barnes_maze_is_a_raised_disk_over_the_lab_floor(scene: DepthScene) -> None:
    """Straight down at its centre the platform lies at the drawn distance; past its rim the lab floor lies the
    elevation (and the platform's thickness) farther; no wall, so a "touching" draw is labelled ok."""
    rng = np.random.default_rng(3)
    r = Rodent(elevation=(0.5, 0.5))
    arena = arenas.barnes(rng, r, reach=0.05)
    radius = arena.extent
    assert arenas.BARNES_DIAMETER[0] / 2 <= radius <= arenas.BARNES_DIAMETER[1] / 2 and len(arena.walls) == 0
    cam = arenas.camera_pose(rng, arena, (0.7, 0.7), 0.0, look=np.zeros(2))
    depth = scene.render(K, None, arenas.transform(arena.shapes, cam), 0.05, 20.0)
    assert depth[212, 256] == pytest.approx(0.7, abs=1e-4)
    for u in range(0, 256, 8):  # along the middle row: the platform out to its rim, then the lab floor under it
        lateral = 0.7 * abs(u + 0.5 - K.cx) / K.fx  # where the pixel's ray meets the platform's plane
        if lateral < 0.98 * radius:  # inside the 20-sided disk's inscribed circle
            assert depth[212, u] == pytest.approx(0.7, abs=2e-3), u
        elif lateral > radius:
            assert depth[212, u] == pytest.approx(0.7 + 0.5, abs=2e-3), u
    assert (depth[212] > 1.1).any() and (depth[212] < 0.8).any()  # both in view
    maker = _maker("mouse", "arena.kinds=[barnes]", "frames.touching=1.0", "frames.absent=0", "frames.partial=0", "full_frame=true")
    got = maker.samples(shard_rng(0, "barnes", 0), 3)
    assert {int(x["status"]) for x in got} == {STATUS["ok"]} and {KINDS[int(x["arena"])] for x in got} == {"barnes"}


def test_a_kind_added_later_keeps_the_codes_samples_were_written_with() -> None:
    assert KINDS[:10] == ("open_square", "open_round", "plus_maze", "y_maze", "home_cage", "operant", "tank", "round_tank",
                          "desk", "room") and KINDS[10] == "barnes"


def test_every_top_arena_kind_has_room_inside_its_walls() -> None:
    rng = np.random.default_rng(2)
    s = settings_for(skeletons.load("mouse"))
    for kind in arenas.RODENT + arenas.FISH:
        arena = arenas.top_arena(rng, kind, s.arena.rodent, s.arena.tank, 0.05)
        assert arena.kind == kind and sum(len(v) for v in arena.shapes.values()) > 4
        for _ in range(20):
            xy, heading = arenas.sample_spot(rng, arena)
            assert arena.inside(xy) and np.isfinite(heading)
            assert arena.wall_distance(np.array([[*xy, 0.01]])) > 0.012, kind  # maze arms: their middle third


def _maker(obj: str, *extra: str) -> SampleMaker:
    skel = skeletons.load(obj)
    return SampleMaker(skel, settings_for(skel, [*SMALL, *extra]))


def test_absent_frame_differs_from_the_same_frame_with_the_object_only_on_its_pixels() -> None:
    maker = _maker("mouse", "full_frame=true")
    rng = shard_rng(0, "absent", 0)
    arena = maker.new_arena(rng)
    sensor = maker.sensors[0]
    draw, extra = maker.compose(rng, sensor, arena, STATUS["ok"])
    frame = maker.finish(rng, sensor, arena, STATUS["ok"], maker.pose([draw])[0], extra)
    empty = replace(frame, posed=None, vertices=None, status=STATUS["absent"])
    with_obj, without = maker.render([frame, empty], full=True)
    assert with_obj["full_mask"].sum() > 50 and not without["full_mask"].any()
    changed = np.abs(with_obj["full"] - without["full"]) > 1e-4  # tiles of an atlas differ by float rounding
    assert np.array_equal(changed, with_obj["full_mask"])
    samples = _maker("mouse", "full_frame=true", "frames.absent=1.0", "frames.touching=0").samples(shard_rng(0, "absent", 1), 3)
    for s in samples:
        assert s["present"] == 0 and s["status"] == STATUS["absent"] and s["object_px"] == 0 and s["fill"] == 0
        assert np.isnan(s["keypoints"]).all() and not s["visible"].any() and s["full"].any()


def _pyrender_px(vertices: np.ndarray, faces: np.ndarray, k: Intrinsics) -> int:
    """Pixels of a mesh (camera frame, metres) that bare pyrender draws at ``k``, nothing else in the scene."""
    import trimesh

    from synth.gl import pyrender, renderer
    from synth.scene import GL_FROM_CV

    scene = pyrender.Scene()
    scene.add(pyrender.Mesh.from_trimesh(trimesh.Trimesh(vertices, faces, process=False)))  # camera frame as the world's
    scene.add(pyrender.IntrinsicsCamera(k.fx, k.fy, k.cx + 0.5, k.cy + 0.5, znear=0.05, zfar=20.0), pose=GL_FROM_CV)
    return int((renderer(k.width, k.height).render(scene, flags=pyrender.RenderFlags.DEPTH_ONLY) > 0).sum())


def test_object_px_alone_counts_the_body_as_pyrender_draws_it_alone() -> None:
    """A full frame's object_px_alone is the body's pixels with nothing else drawn, as bare pyrender counts them;
    a box laid over the body takes pixels from object_px and none from object_px_alone."""
    maker = _maker("mouse", "full_frame=true", "frames.touching=0")
    rng = shard_rng(0, "alone", 0)
    arena = maker.new_arena(rng)
    sensor = maker.sensors[0]
    draw, extra = maker.compose(rng, sensor, arena, STATUS["ok"])
    frame = maker.finish(rng, sensor, arena, STATUS["ok"], maker.pose([draw])[0], extra)
    top = frame.vertices[np.argmin(frame.vertices[:, 2])]  # the body's point nearest the camera
    lid = np.eye(4)
    lid[:3, :3] *= 0.03  # a 3 cm box a centimetre in front of it
    lid[:3, 3] = top - [0, 0, 0.01 + 0.03]
    covered = replace(frame, shapes={**frame.shapes, "box": [*frame.shapes.get("box", []), lid]})
    plain, hidden = maker.render([frame, covered], full=True)
    oracle = _pyrender_px(frame.vertices, maker.scene.object_faces, sensor.k)
    assert oracle > 200 and abs(plain["alone_px"] - oracle) <= 0.03 * oracle, (plain["alone_px"], oracle)
    assert hidden["alone_px"] == plain["alone_px"]
    assert hidden["full_mask"].sum() < 0.8 * plain["full_mask"].sum() <= plain["alone_px"]


def test_a_stored_background_is_the_same_view_without_the_object() -> None:
    """frames.background=true: the frames are the same bytes as without it; their background is farther than the
    frame under every keypoint in view (the floor under the body), and elsewhere within the sensor's noise."""
    plain = _maker("mouse", "full_frame=true", "frames.touching=0").samples(shard_rng(0, "bg", 0), 3)
    with_bg = _maker("mouse", "full_frame=true", "frames.touching=0", "frames.background=true").samples(shard_rng(0, "bg", 0), 3)
    for a, b in zip(plain, with_bg, strict=True):
        assert "background" not in a and b["background"].shape == b["full"].shape
        for key in ("full", "depth", "keypoints"):
            np.testing.assert_array_equal(a[key], b[key])
        frame, bg = b["full"].astype(np.float64), b["background"].astype(np.float64)
        u, v = np.round(b["uv_frame"][b["visible"] > 0]).astype(int).T
        under = (frame[v, u] > 0) & (bg[v, u] > 0)
        assert under.sum() >= 3 and (bg[v, u][under] - frame[v, u][under] > 10).all(), bg[v, u] - frame[v, u]
        both = (frame > 0) & (bg > 0)
        assert np.median(np.abs(frame - bg)[both]) <= 3.0  # two noise draws of the same surfaces


def test_a_held_out_arena_kind_never_appears() -> None:
    train = _maker("mouse", "arena.kinds=[open_square, home_cage]", "arena.reuse=2").samples(shard_rng(0, "train", 0), 24)
    assert {int(s["arena"]) for s in train} == {KINDS.index("open_square"), KINDS.index("home_cage")}
    test = _maker("mouse", "arena.kinds=[plus_maze, y_maze]", "arena.reuse=2").samples(shard_rng(0, "test", 0), 12)
    assert {KINDS[int(s["arena"])] for s in test} <= {"plus_maze", "y_maze"}


def test_statuses_are_labelled_and_match_the_geometry() -> None:
    maker = _maker("mouse", "frames.absent=0.25", "frames.partial=0.25", "frames.touching=0.25")
    samples = maker.samples(shard_rng(0, "status", 0), 40)
    status = np.array([int(s["status"]) for s in samples])
    assert set(status) == set(STATUS.values())
    for s in samples:
        k = Intrinsics.from_array(s["frame_intrinsics"])
        if s["status"] == STATUS["absent"]:
            continue
        uv = s["uv_frame"]
        outside = (uv < -0.5).any(1) | (uv[:, 0] > k.width - 0.5) | (uv[:, 1] > k.height - 0.5)
        assert outside.any() == (s["status"] == STATUS["partial"])
        assert s["visible"].any() and s["present"] == 1


def test_frames_asked_partly_out_of_view_keep_their_share() -> None:
    """frames.partial is the share of such frames in the split, within two binomial sd: each frame
    drawn so is panned across an edge that cuts its keypoints (its labels: some keypoints outside)."""
    maker = _maker("mouse", "frames.partial=0.4", "frames.touching=0.0", "arena.kinds=[open_square, open_round, home_cage]")
    samples = maker.samples(shard_rng(0, "share", 0), 50)
    share = np.mean([int(s["status"]) == STATUS["partial"] for s in samples])
    assert abs(share - 0.4) <= 2 * np.sqrt(0.4 * 0.6 / 50), share
    for s in samples:
        k = Intrinsics.from_array(s["frame_intrinsics"])
        uv = s["uv_frame"]
        outside = (uv < -0.5).any(1) | (uv[:, 0] > k.width - 0.5) | (uv[:, 1] > k.height - 0.5)
        assert outside.any() == (int(s["status"]) == STATUS["partial"]) and not outside.all()


def test_touching_puts_the_object_against_a_wall() -> None:
    maker = _maker("mouse", "arena.kinds=[open_square, operant]")
    rng = shard_rng(0, "touch", 0)
    for _ in range(6):
        arena = maker.new_arena(rng)
        sensor = maker.sensors[0]
        draw, extra = maker.compose(rng, sensor, arena, STATUS["touching"])
        p, verts = maker.settle(rng, maker.pose([draw])[0], extra[1], extra[2])
        cam = extra[1].cam
        pts = np.linalg.solve(cam[:3, :3], (verts - cam[:3, 3]).T).T  # back into the arena frame
        assert arena.wall_distance(pts) < 0.004
        above = pts[:, 2] - arena.floor.height(pts[:, :2])
        assert above.min() == pytest.approx(0.0, abs=0.005)  # and on the floor (bowls: its tangent plane)


def test_hand_scenes_put_the_hand_nearest_and_things_behind() -> None:
    samples = _maker("hand", "full_frame=true", "frames.touching=0.0").samples(shard_rng(0, "hand", 0), 4)
    for s in samples:
        assert KINDS[int(s["arena"])] in ("desk", "room") and s["present"] == 1
        full = s["full"].astype(float)
        assert (full > 0).mean() > 0.3  # table, body, walls fill the frame
        assert s["object_px"] > 100


def test_training_crops_are_crops_of_the_full_frame() -> None:
    """The region-of-interest render (shifted intrinsics) holds the arena around the object exactly
    as cropping the full frame does, so crops look like the full frames' crops."""
    import cv2

    from synth.camera import crop_from_frame

    maker = _maker("mouse", "full_frame=true", "crop_px=64")
    rng = shard_rng(0, "crop", 0)
    arena = maker.new_arena(rng)
    for status in (STATUS["ok"], STATUS["touching"]):
        draw, extra = maker.compose(rng, maker.sensors[0], arena, status)
        frame = maker.finish(rng, maker.sensors[0], arena, status, maker.pose([draw])[0], extra)
        r = maker.render([frame], full=True)[0]
        box, _ = maker.crop_of(frame)
        cut = crop_from_frame(r["full"], frame.sensor.k, box, 64)
        edges = cv2.dilate((cv2.morphologyEx(r["crop"], cv2.MORPH_GRADIENT, np.ones((3, 3))) > 0.005).astype(np.uint8),
                           np.ones((3, 3))) > 0
        same = np.abs(r["crop"] - cut) < 1e-3
        assert same[~edges].mean() > 0.99 and (r["crop"] > 0).mean() > 0.9  # the arena fills the crop


def _in_box(m: np.ndarray, rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, n: int) -> np.ndarray:
    """``n`` points (n, 3) of a unit-shape box matrix ``m`` (4, 4), drawn within [lo, hi] of its unit cube."""
    unit = rng.uniform(lo, hi, (n, 3))
    return unit @ m[:3, :3].T + m[:3, 3]


@pytest.mark.parametrize("kind", ["plus_maze", "y_maze", "open_square", "operant"])
def test_a_point_inside_a_wall_crosses_it_and_one_on_the_floor_does_not(kind: str) -> None:
    """The oracle is the arena's own boxes, as they are drawn: points in the outer half of a wall's
    box (away from its ends, below its top) cross; points on an arm's or the arena's floor do not."""
    rng = np.random.default_rng(5)
    r = Rodent(open_arms=0.0, wall_thickness=(0.008, 0.02))
    arena = arenas.top_arena(rng, kind, r, settings_for(skeletons.load("fish")).arena.tank, 0.09)
    boxes = arena.shapes["box"]
    tops = np.array([m[2, 3] + abs(m[2, 2]) / 2 for m in boxes])
    walls = [m for m, top in zip(boxes, tops, strict=True) if top > 0.05]  # floors lie at or below z = 0
    assert len(walls) >= len(arena.walls)
    outer = []
    for m in walls[: len(arena.walls)]:  # within the face's length: a box is its face plus a thickness at each end
        length, thick = np.linalg.norm(m[:3, :2], axis=0)
        along = 0.45 * (length - 2 * thick) / length
        outer.append(_in_box(m, rng, [-along, -0.5, -0.4], [along, -0.05, 0.4], 50))
    outer = np.concatenate(outer)
    outer = outer[outer[:, 2] > 0.0]
    assert len(outer) > 100 and all(arena.crossing(p[None]) for p in outer)
    for _ in range(200):
        xy, _ = arenas.sample_spot(rng, arena)
        assert not arena.crossing(np.array([[*xy, 0.01]])), (kind, xy)
    assert not arena.crossing(np.array([[*arena.walls[0].mean(0), 0.5]]))  # above a wall's top: over it, not through


def _inside_walls(arena: arenas.TopArena, pts: np.ndarray, margin: float) -> np.ndarray:
    """Which points (N, 3) lie inside a wall's box along its face's length (the box runs a thickness
    past each end of it), deeper than ``margin`` metres from its faces."""
    inside = np.zeros(len(pts), bool)
    for m in arena.shapes["box"]:
        if m[2, 3] + abs(m[2, 2]) / 2 <= 0.05:  # floors
            continue
        size = np.linalg.norm(m[:3, :3], axis=0)
        local = (pts - m[:3, 3]) @ (m[:3, :3] / size)  # box axes, metres
        half = np.array([size[0] / 2 - size[1], size[1] / 2, size[2] / 2])  # along its face: the face's length
        inside |= np.all(np.abs(local) < half - margin, 1)
    return inside


def test_no_body_passes_through_a_maze_wall() -> None:
    """Single frames in narrow maze arms: a drawn pose whose trunk lies inside a wall's box (the
    oracle: the boxes as drawn) is drawn again, and such draws are common enough to need it."""
    maker = _maker("mouse", "arena.kinds=[y_maze, plus_maze]")
    rng = shard_rng(0, "maze", 0)
    first_through = 0
    for i in range(40):
        arena = maker.new_arena(rng)
        status = STATUS["touching"] if i % 4 == 0 else STATUS["ok"]
        draw, extra = maker.compose(rng, maker.sensors[0], arena, status)
        p = maker.pose([draw])[0]
        state = rng.bit_generator.state
        _, verts = maker.settle(rng, p, extra[1], extra[2], rear=extra[3])
        rng.bit_generator.state = state  # finish settles it again, the same way
        cam = extra[1].cam
        first_through += bool(_inside_walls(arena, (verts[maker.trunk] - cam[:3, 3]) @ cam[:3, :3], 0.002).any())
        frame = maker.finish(rng, maker.sensors[0], arena, status, p, extra)
        assert frame is not None and frame.status == status
        cam = frame.shapes["box"][0] @ np.linalg.inv(arena.shapes["box"][0])  # camera <- arena, as the frame drew it
        trunk = (frame.vertices[maker.trunk] - cam[:3, 3]) @ cam[:3, :3]
        assert not _inside_walls(arena, trunk, 0.002).any(), f"draw {i}: a trunk inside a wall"
    assert first_through >= 6, first_through


def test_a_walk_in_a_maze_keeps_the_body_out_of_the_walls() -> None:
    """Sequences in maze arms: the walker keeps the trunk's front and back on the arms' floor, turns where
    the body fits, follows the arm beyond the junction and bends the spine no more than the arm has room
    for, so the trunk stays out of the walls (the oracle: the boxes as drawn). Before, 41% of plus-maze
    and 48% of Y-maze sequence frames had it in a wall; the first version of this walker, 16% here."""
    maker = _maker("mouse", "arena.kinds=[y_maze, plus_maze]", "full_frame=true")
    rng = shard_rng(0, "maze walk", 0)
    through, frames = 0, 0
    for _ in range(6):
        arena = maker.new_arena(rng)
        walk = top_sequence(rng, maker, maker.sensors[0], arena, 32, (0, 0))
        cam = walk[0].shapes["box"][0] @ np.linalg.inv(arena.shapes["box"][0])  # camera <- arena, fixed in a sequence
        through += sum(bool(_inside_walls(arena, (f.vertices[maker.trunk] - cam[:3, 3]) @ cam[:3, :3], 0.002).any()) for f in walk)
        frames += len(walk)
    assert through <= 0.02 * frames, f"{through} of {frames} frames with the trunk in a wall"


def test_a_walk_in_a_maze_stays_on_its_arms_and_goes_somewhere() -> None:
    """The maze walker's floor positions stay on the arms, and it walks (3 s: a median of 9 cm here, an open
    field's 4 cm), not stuck where a turn does not fit (a first version stood at arm ends)."""
    maker = _maker("mouse", "arena.kinds=[y_maze, plus_maze]", "full_frame=true")
    rng = shard_rng(0, "maze motion", 0)
    travel = []
    for _ in range(8):
        arena = maker.new_arena(rng)
        m = top_motion(rng, maker, maker.sensors[0], maker.top_context(rng, maker.sensors[0], arena), 90, 1.0)
        assert all(arenas.on_arms(arena, xy, 0.0) for xy in m["xy"])
        travel.append(float(np.linalg.norm(np.diff(m["xy"], axis=0), axis=1).sum()))
    assert np.median(travel) > 0.03, travel


def test_full_frame_shards_take_every_camera_in_turn(tmp_path) -> None:
    """A full-frame split's shard k is seen by camera k (mod the cameras) with its frame size: four shards
    of the mouse's "auto" cameras hold the PrimeSense (its sidecar's), the Kinect v2 and both RealSense
    modes once each, whatever the shards' generators draw (two random draws per shard left test_full
    without two of them)."""
    from synth.generate import Job, generate
    from synth.shards import Split

    skel = skeletons.load("mouse")
    s = settings_for(skel, ["crop_px=32", "full_frame=true", "frames.cameras=[auto]", "frames.absent=0", "shard_size=1"])
    generate(Job("mouse", s, "cams", 4, tmp_path / "cams", seed=5), workers=1, progress=False)
    split = Split(tmp_path / "cams")
    sizes = [tuple(int(v) for v in split[i]["frame_intrinsics"][4:]) for i in range(4)]
    assert sizes == [(640, 480), (512, 424), (848, 480), (1280, 720)]
    assert [split[i]["full"].shape for i in range(4)] == [(h, w) for w, h in sizes]
