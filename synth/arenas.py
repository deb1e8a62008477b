"""Arenas as labs build them, as 4 x 4 matrices of unit shapes (see :func:`synth.scene.unit`).

Mouse: square and round open fields (a bucket is a ring of wall segments), plus and Y mazes (raised
arms, walled or open), Barnes mazes (a raised round platform), home cages (bedding, rim, lid edge,
hopper) and operant chambers (lever, food port, nose pokes, grid floor); fish: tanks with glass
walls, a rim and a water surface. They are built in an *arena frame* (metres, z up, the floor's
centre at the origin) and seen through :func:`camera_pose`; their surroundings (table, lab floor,
equipment, cables) come with them. Hand scenes (desk or room, forearm, body, held and nearby
objects) are built in the camera frame around the posed hand. Pure functions: the generator comes in, matrices come out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from synth.cameras import CAMERAS
from synth.settings import Background, HandScene, Rodent, Tank

Shapes = dict[str, list[np.ndarray]]  # unit-shape kind -> (4, 4) matrices
RODENT = ("open_square", "open_round", "plus_maze", "y_maze", "home_cage", "operant", "barnes")
FISH = ("tank", "round_tank")
HAND = ("desk", "room")
KINDS = (*RODENT[:6], *FISH, *HAND, *RODENT[6:])  # the uint8 ``arena`` label of a sample indexes this tuple: a kind
# added later goes last, so the samples already written keep their codes
BARNES_DIAMETER = (0.7, 1.2)  # metres: a Barnes maze for mice (a rat's is 1.2-1.5 m)
FAMILY = {**{k: "rodent" for k in RODENT}, **{k: "fish" for k in FISH}, **{k: "hand" for k in HAND}}
# Per-sample label codes (uint8): ``status`` of the object in the frame, ``camera`` that recorded it.
STATUS = {"ok": 0, "absent": 1, "partial": 2, "touching": 3}
STATUS_NAME = {v: k for k, v in STATUS.items()}  # a sample's status code -> its name
CAMERA_CODES = ("sidecar", *CAMERAS)
CROSS_TOL = 0.002  # metres a body may sink into a wall's face (its mesh against a wall it touches)


# --- unit-shape matrices ---------------------------------------------------------------------------

def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def shape(rotation: np.ndarray, center: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(4, 4): a unit shape scaled by ``size`` (3,), turned by ``rotation``, centred at ``center``."""
    m = np.eye(4)
    m[:3, :3] = rotation @ np.diag(size)
    m[:3, 3] = center
    return m


def box(center, size, yaw: float = 0.0) -> np.ndarray:
    """A box of ``size`` (x, y, z) turned by ``yaw`` about z."""
    return shape(rot_z(yaw), np.asarray(center, float), np.asarray(size, float))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ten times more on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def rod(a, b, radius: float) -> np.ndarray:
    """A cylinder of ``radius`` from point ``a`` to point ``b``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    length = math.sqrt(float(axis @ axis)) or 1e-6
    z = axis / length
    x = cross(np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0]), z)
    x /= math.sqrt(float(x @ x))
    return shape(np.stack([x, cross(z, x), z], 1), (a + b) / 2, np.array([radius, radius, length]))


def ball(center, radii) -> np.ndarray:
    return shape(np.eye(3), np.asarray(center, float), np.broadcast_to(np.asarray(radii, float), 3))


def transform(shapes: Shapes, m: np.ndarray) -> Shapes:
    """Every matrix of ``shapes`` carried by the rigid ``m`` (4, 4), e.g. camera <- arena."""
    return {k: list(m @ np.asarray(v)) for k, v in shapes.items() if v}


def merge(*parts: Shapes) -> Shapes:
    out: Shapes = {}
    for part in parts:
        for k, v in part.items():
            out.setdefault(k, []).extend(v)
    return out


# --- what an arena is ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Floor:
    """Floor surface height above arena (x, y): ``grad . xy + bowl ((x / sx)^2 + (y / sy)^2)``."""

    grad: tuple[float, float] = (0.0, 0.0)
    bowl: float = 0.0
    scale: tuple[float, float] = (1.0, 1.0)

    def height(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) -> (...) metres."""
        xy = np.asarray(xy, float)
        q = (xy / np.asarray(self.scale)) ** 2
        return xy @ np.asarray(self.grad) + self.bowl * q.sum(-1)

    def normal(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) -> (..., 3) unit upward normals."""
        xy = np.asarray(xy, float)
        g = np.asarray(self.grad) + 2 * self.bowl * xy / np.asarray(self.scale) ** 2
        n = np.concatenate([-g, np.ones((*g.shape[:-1], 1))], -1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Region:
    """Where the object's centre may stand: a rectangle (centre, axis angle, half length and half
    width) or a disk (``disk``: radius ``half[0]``); in maze arms the heading follows the axis."""

    center: tuple[float, float]
    angle: float
    half: tuple[float, float]
    aligned: bool = False
    disk: bool = False

    @property
    def area(self) -> float:
        return math.pi * self.half[0] ** 2 if self.disk else 4 * max(self.half[0], 1e-3) * max(self.half[1], 1e-3)

    def distance(self, xy: np.ndarray) -> float:
        """Metres from ``xy`` to the region (0 inside)."""
        d = np.asarray(xy, float) - self.center
        if self.disk:
            return max(0.0, float(np.linalg.norm(d)) - self.half[0])
        c, s = math.cos(self.angle), math.sin(self.angle)
        out = np.maximum(np.abs([d @ [c, s], d @ [-s, c]]) - self.half, 0)
        return float(np.linalg.norm(out))

    def contains(self, xy: np.ndarray) -> bool:
        d = np.asarray(xy, float) - self.center
        if self.disk:
            return bool(d @ d <= self.half[0] ** 2)
        c, s = math.cos(self.angle), math.sin(self.angle)
        along, across = d @ [c, s], d @ [-s, c]
        return abs(along) <= self.half[0] + 1e-9 and abs(across) <= self.half[1] + 1e-9


@dataclass(frozen=True)
class Water:
    """The water surface of a tank: a polygon (P, 2) in the arena frame at height ``level``, and the
    fraction ``dropout`` of it where the sensor gets no return (0: no effect)."""

    polygon: np.ndarray
    level: float
    dropout: float
    waves: np.ndarray  # (K, 3): wave vector (x, y) per metre and phase, of the dropout pattern
    glare: float  # radius (m) of the no-return spot straight below the camera, 0 for none


@dataclass(frozen=True)
class TopArena:
    """An arena seen from above, in its own frame: shapes, floor, free regions and wall faces."""

    kind: str
    shapes: Shapes
    floor: Floor
    regions: tuple[Region, ...]
    walls: np.ndarray  # (W, 2, 2) inner faces as segments (x, y)
    normals: np.ndarray  # (W, 2) pointing into the arena
    heights: np.ndarray  # (W,) wall tops above z = 0
    extent: float  # radius of the arena's footprint
    water: Water | None = None
    meta: dict = field(default_factory=dict)

    def inside(self, xy: np.ndarray, tol: float = 0.0) -> bool:
        """Whether ``xy`` lies within ``tol`` metres of a free region."""
        return any(r.distance(xy) <= tol for r in self.regions)

    def crossing(self, points: np.ndarray, tol: float = CROSS_TOL) -> bool:
        """Whether any of ``points`` (N, 3), below the wall tops, lies more than ``tol`` metres beyond
        a wall's inner face, within the wall's length: a body through a wall, or hanging from an arm
        into the void beyond it. Arenas' walls face their inside, so a point in one maze arm never
        falls within the length of another arm's walls."""
        if not len(self.walls) or not len(points):
            return False
        xy = points[:, :2]
        c = xy.mean(0)
        radius = float(np.sqrt(((xy - c) ** 2).sum(1).max()))
        near = ((c - self.walls[:, 0]) * self.normals).sum(1) < radius - tol  # the others face every point from inside
        if not near.any():
            return False
        a, b, n = self.walls[near, 0], self.walls[near, 1], self.normals[near]  # (W, 2)
        d = b - a
        along = xy @ d.T - (a * d).sum(1)  # (N, W): t times |d|^2
        inward = xy @ n.T - (a * n).sum(1)
        below = points[:, 2:3] < self.heights[near][None, :]
        return bool(np.any(below & (along > 0) & (along < (d * d).sum(1)) & (inward < -tol)))

    def wall_distance(self, points: np.ndarray) -> float:
        """Least distance (m) from points (N, 3) below the wall tops to the walls' inner faces."""
        if not len(self.walls):
            return np.inf
        a, b = self.walls[:, 0], self.walls[:, 1]  # (W, 2)
        d = b - a
        t = np.clip(((points[:, None, :2] - a) * d).sum(-1) / (d * d).sum(-1), 0, 1)  # (N, W)
        gap = np.linalg.norm(points[:, None, :2] - (a + t[..., None] * d), axis=-1)
        below = points[:, 2:3] < self.heights[None, :]
        return float(np.where(below, gap, np.inf).min())


# --- pieces ----------------------------------------------------------------------------------------

def _walls(points: np.ndarray, heights: np.ndarray, thick: float, bottom: float,
           closed: bool = True) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Walls whose inner faces run through ``points`` (P, 2), counter-clockwise so that the inside is
    on the left: boxes, segments (W, 2, 2) and inward normals (W, 2)."""
    a = points
    b = np.roll(points, -1, 0) if closed else points[1:]
    a = a if closed else points[:-1]
    boxes, segs, normals = [], [], []
    for p, q, h in zip(a, b, np.broadcast_to(heights, len(a)), strict=True):
        d = q - p
        length = float(np.linalg.norm(d))
        n = np.array([-d[1], d[0]]) / length  # left of p -> q: inside
        mid = (p + q) / 2 - n * thick / 2
        boxes.append(box([*mid, (h + bottom) / 2], [length + 2 * thick, thick, h - bottom], math.atan2(d[1], d[0])))
        segs.append([p, q])
        normals.append(n)
    return boxes, np.array(segs).reshape(-1, 2, 2), np.array(normals).reshape(-1, 2)


def _rectangle(hx: float, hy: float) -> np.ndarray:
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])


def _circle(radius: float, n: int) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return radius * np.stack([np.cos(a), np.sin(a)], 1)


def _floor(rng: np.random.Generator, r: Rodent, half: tuple[float, float], round_: bool,
           thick: float = 0.012) -> tuple[Floor, Shapes, float]:
    """Flat, bowl-shaped or sloped floor under a footprint of half sizes ``half``; returns the floor,
    its shapes and how far below z = 0 it reaches inside the footprint (walls go down that far)."""
    u = rng.random()
    hx, hy = half
    if u < r.bowl:
        depth = rng.uniform(*r.bowl_depth)
        kind, scale = ("round_dish", (hx, hx)) if round_ else ("dish", (math.sqrt(2) * hx, math.sqrt(2) * hy))
        size = [hx, hx, depth] if round_ else [hx, hy, depth]
        slab = box([0, 0, -thick / 2], [2 * hx + 0.04, 2 * hy + 0.04, thick])
        return Floor((0.0, 0.0), depth, scale), {kind: [shape(np.eye(3), np.zeros(3), np.array(size))], "box": [slab]}, thick
    if u < r.bowl + r.slope:
        slope = math.radians(rng.uniform(*r.slope_deg))
        axis = rng.uniform(0, 2 * np.pi)
        tilt = Rotation.from_rotvec(slope * np.array([math.cos(axis), math.sin(axis), 0.0])).as_matrix()
        n = tilt[:, 2]
        slab = shape(tilt, tilt @ [0, 0, -thick / 2], np.array([2 * hx + 0.04, 2 * hy + 0.04, thick]))
        drop = math.tan(slope) * math.hypot(hx, hy)
        return Floor((-n[0] / n[2], -n[1] / n[2])), {"box": [slab]}, drop + thick
    return Floor(), {"box": [box([0, 0, -thick / 2], [2 * hx + 0.04, 2 * hy + 0.04, thick])]}, thick


def _inset_rect(hx: float, hy: float, inset: float) -> Region:
    return Region((0.0, 0.0), 0.0, (max(hx - inset, 0.005), max(hy - inset, 0.005)))


# --- mouse arenas ----------------------------------------------------------------------------------

def open_square(rng: np.random.Generator, r: Rodent, reach: float) -> TopArena:
    """A square or slightly oblong open field."""
    lx = rng.uniform(*r.open_size)
    ly = lx * rng.uniform(0.8, 1.25)
    h, t = rng.uniform(*r.wall_height), rng.uniform(*r.wall_thickness)
    floor, shapes, drop = _floor(rng, r, (lx / 2, ly / 2), False)
    boxes, segs, normals = _walls(_rectangle(lx / 2, ly / 2), np.array([h]), t, -drop)
    shapes["box"] += boxes
    return TopArena("open_square", shapes, floor, (_inset_rect(lx / 2, ly / 2, reach),), segs, normals,
                    np.full(len(segs), h), math.hypot(lx, ly) / 2 + t)


def open_round(rng: np.random.Generator, r: Rodent, reach: float) -> TopArena:
    """A round open field or bucket: a ring of wall segments."""
    radius = rng.uniform(*r.open_size) / 2
    h, t = rng.uniform(*r.wall_height), rng.uniform(*r.wall_thickness)
    n = max(16, int(2 * np.pi * radius / 0.03))
    floor, shapes, drop = _floor(rng, r, (radius, radius), True)
    boxes, segs, normals = _walls(_circle(radius, n), np.array([h]), t, -drop)
    shapes["box"] += boxes
    return TopArena("open_round", shapes, floor, (Region((0.0, 0.0), 0.0, (max(radius - reach, 0.005), 0.0), disk=True),),
                    segs, normals, np.full(len(segs), h), radius + t)


def _arms(angles: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(direction, left perpendicular) unit vectors of maze arms."""
    return [(np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])) for a in angles]


def maze(rng: np.random.Generator, r: Rodent, reach: float, arms: int) -> TopArena:
    """A raised plus (4 arms; two may be open) or Y (3 arms) maze above the lab floor."""
    w, length = rng.uniform(*r.arm_width), rng.uniform(*r.arm_length)
    h, t = rng.uniform(*r.wall_height), rng.uniform(*r.wall_thickness)
    h = min(h, 0.25)  # maze walls are lower than open-field walls
    yaw = rng.uniform(0, 2 * np.pi)
    angles = yaw + 2 * np.pi * np.arange(arms) / arms
    start = w / 2 if arms == 4 else w / (2 * math.sqrt(3))  # where neighbouring arms' side walls meet
    open_pair = arms == 4 and rng.random() < r.open_arms
    thick = 0.015
    shapes: Shapes = {"box": [], "cylinder": [rod([0, 0, -thick], [0, 0, 0], w / math.sqrt(3) if arms == 3 else w / 2)]}
    if arms == 4:
        shapes["box"].append(box([0, 0, -thick / 2], [w, w, thick], yaw))
    # the junction: a mouse there heads along an arm, within a quarter arm width of the centre (drawn
    # anywhere in the centre square at any heading, its body crossed a wall in nearly every draw, and the
    # square drew 37-44% of them)
    segs, normals, regions = [], [], [Region((0.0, 0.0), float(yaw), (w / 4, w / 4), aligned=True)]
    for i, (u, v) in enumerate(_arms(angles)):
        mid = u * (length / 2)
        shapes["box"].append(box([*mid, -thick / 2], [length, w, thick], angles[i]))
        walled = not (open_pair and i % 2 == 0)
        regions.append(Region(tuple(u * (start + length) / 2), float(angles[i]),  # the arm's floor beyond the junction
                              (max((length - start) / 2 - 0.5 * reach, 0.01), max(w / 2 - 0.25 * reach, 0.0)), aligned=True))
        if walled:
            right = np.array([u * start - v * w / 2, u * length - v * w / 2])  # inside on the left of each
            end = np.array([u * length - v * w / 2, u * length + v * w / 2])
            left = np.array([u * length + v * w / 2, u * start + v * w / 2])
            for pts in (right, end, left):
                b, sg, nm = _walls(pts, np.array([h]), t, -thick, closed=False)
                shapes["box"] += b
                segs.append(sg)
                normals.append(nm)
        elif rng.random() < 0.5:  # open arms often have a low ledge
            for side in (1, -1):
                a, b_ = u * start + side * v * w / 2, u * length + side * v * w / 2
                shapes["box"].append(box([*((a + b_) / 2 + side * v * 0.003), 0.0025], [length - start, 0.006, 0.005], angles[i]))
    elevation = rng.uniform(*r.elevation)
    shapes["box"].append(box([0, 0, -elevation - 0.01], [3.0, 3.0, 0.02]))  # the lab floor
    segs_a = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
    normals_a = np.concatenate(normals) if normals else np.zeros((0, 2))
    kind = "plus_maze" if arms == 4 else "y_maze"
    return TopArena(kind, shapes, Floor(), tuple(regions), segs_a, normals_a, np.full(len(segs_a), h), length + t,
                    meta={"elevation": elevation, "open_arms": open_pair, "arm_angles": tuple(float(a) for a in angles),
                          "arm_width": w, "arm_length": length})


def barnes(rng: np.random.Generator, r: Rodent, reach: float) -> TopArena:
    """A Barnes maze: a round platform raised above the lab floor, no walls, the mouse anywhere on it but
    its rim. Its escape holes are not drawn (they would show the floor below through the platform)."""
    radius = rng.uniform(*BARNES_DIAMETER) / 2
    thick = 0.015
    elevation = rng.uniform(*r.elevation)
    shapes: Shapes = {"cylinder": [rod([0, 0, -thick], [0, 0, 0], radius)],
                      "box": [box([0, 0, -elevation - 0.01], [3.0, 3.0, 0.02])]}  # the lab floor
    return TopArena("barnes", shapes, Floor(), (Region((0.0, 0.0), 0.0, (max(radius - reach, 0.005), 0.0), disk=True),),
                    np.zeros((0, 2, 2)), np.zeros((0, 2)), np.zeros(0), radius, meta={"elevation": elevation})


def on_arms(arena: TopArena, xy: np.ndarray, margin: float) -> bool:
    """A maze's floor: whether ``xy`` lies on an arm (from the maze's centre to the arm's end) at least
    ``margin`` metres inside its sides and end. The free regions say where a single frame's body may
    be centred; a walk from arm to arm crosses the junction between them, where no region reaches."""
    w, length = arena.meta["arm_width"], arena.meta["arm_length"]
    for a in arena.meta["arm_angles"]:
        along = xy[0] * math.cos(a) + xy[1] * math.sin(a)
        if -margin <= along <= length - margin and abs(-xy[0] * math.sin(a) + xy[1] * math.cos(a)) <= w / 2 - margin:
            return True
    return False


def home_cage(rng: np.random.Generator, r: Rodent, reach: float) -> TopArena:
    """A home cage: bedding on the floor, flared walls with a rim, maybe the lid's edge and hopper."""
    lx = rng.uniform(*r.cage_length)
    ly = lx * rng.uniform(0.55, 0.7)
    h = min(rng.uniform(*r.wall_height), 0.18)
    t = 0.004
    shapes: Shapes = {"box": [box([0, 0, -0.006], [lx + 0.03, ly + 0.03, 0.012])], "ball": [], "bar": []}
    flare = rng.uniform(0.0, 0.025)
    boxes, segs, normals = _walls(_rectangle(lx / 2, ly / 2), np.array([h]), t, -0.012)
    for b, n in zip(boxes, normals, strict=True):  # lean each wall outward by ``flare`` at the top
        axis = np.array([-n[1], n[0], 0.0])
        lean = Rotation.from_rotvec(axis * math.atan2(flare, h)).as_matrix()
        pivot = np.array([*(b[:3, 3][:2] + n * t / 2), 0.0])
        b[:3, :3] = lean @ b[:3, :3]
        b[:3, 3] = pivot + lean @ (b[:3, 3] - pivot)
    shapes["box"] += boxes
    for _ in range(rng.integers(20, 60)):  # bedding: flattened lumps
        xy = rng.uniform(-1, 1, 2) * [lx / 2 - 0.01, ly / 2 - 0.01]
        rad = rng.uniform(0.01, 0.035)
        shapes["ball"].append(ball([*xy, 0.0], [rad, rad * rng.uniform(0.6, 1.0), rng.uniform(0.002, 0.008)]))
    rim_w = rng.uniform(0.01, 0.025)
    rim = _walls(_rectangle(lx / 2 + flare + rim_w, ly / 2 + flare + rim_w), np.array([h + 0.004]), rim_w, h - 0.004)[0]
    shapes["box"] += rim
    end = rng.choice([-1, 1])
    if rng.random() < 0.5:  # the wire lid pushed over one end: bars at the rim
        span = rng.uniform(0.3, 0.6) * lx
        x0 = end * (lx / 2 + flare) - end * span
        for y in np.arange(-ly / 2, ly / 2, rng.uniform(0.008, 0.015)):
            shapes["bar"].append(rod([x0, y, h + 0.006], [end * (lx / 2 + flare + rim_w), y, h + 0.006], 0.0015))
        shapes["box"].append(box([x0, 0, h + 0.006], [0.008, ly + 2 * flare, 0.008]))
    if rng.random() < 0.5:  # food hopper hanging into the cage at one end
        x = end * (lx / 2 - 0.05)
        shapes["box"].append(shape(Rotation.from_euler("y", end * 30, degrees=True).as_matrix(),
                                   np.array([x, 0.0, h - 0.035]), np.array([0.07, 0.7 * ly, 0.05])))
    inset = reach
    return TopArena("home_cage", shapes, Floor(), (_inset_rect(lx / 2, ly / 2, inset),), segs, normals,
                    np.full(len(segs), h), math.hypot(lx, ly) / 2 + flare + rim_w)


def operant(rng: np.random.Generator, r: Rodent, reach: float) -> TopArena:
    """An operant chamber: tall walls, a lever, a food port, nose pokes and lights; maybe a grid floor."""
    lx = rng.uniform(*r.chamber_size)
    ly = lx * rng.uniform(0.8, 1.2)
    h, t = max(rng.uniform(*r.wall_height), 0.18), rng.uniform(*r.wall_thickness)
    shapes: Shapes = {"box": [], "cylinder": [], "bar": []}
    if rng.random() < 0.6:  # grid floor of bars over a tray
        pitch, rad = rng.uniform(0.008, 0.013), rng.uniform(0.0015, 0.0025)
        for x in np.arange(-lx / 2 + pitch / 2, lx / 2, pitch):
            shapes["bar"].append(rod([x, -ly / 2, -rad], [x, ly / 2, -rad], rad))
        shapes["box"].append(box([0, 0, -rng.uniform(0.02, 0.05)], [lx, ly, 0.004]))
    else:
        shapes["box"].append(box([0, 0, -0.006], [lx + 0.02, ly + 0.02, 0.012]))
    boxes, segs, normals = _walls(_rectangle(lx / 2, ly / 2), np.array([h]), t, -0.06)
    shapes["box"] += boxes
    for w in rng.choice(4, size=rng.integers(1, 3), replace=False):  # equipped walls
        a, b = segs[w]
        n, d = normals[w], (b - a) / np.linalg.norm(b - a)
        yaw = math.atan2(d[1], d[0])
        mid = (a + b) / 2
        port = mid + d * rng.uniform(-0.3, 0.3) * np.linalg.norm(b - a)
        shapes["box"].append(box([*(port + n * 0.012), 0.02], [rng.uniform(0.03, 0.05), 0.025, 0.04], yaw))  # food port
        for side in (-1, 1):
            if rng.random() < 0.7:  # levers either side
                lever = port + side * d * rng.uniform(0.05, 0.08)
                shapes["box"].append(box([*(lever + n * 0.01), rng.uniform(0.02, 0.06)], [rng.uniform(0.02, 0.04), 0.02, 0.005], yaw))
                shapes["cylinder"].append(rod([*lever, h * 0.6], [*(lever + n * 0.012), h * 0.6], 0.006))  # cue light
        shapes["box"].append(box([*(mid + n * 0.01), h - 0.03], [0.04, 0.02, 0.02], yaw))  # house light
    if rng.random() < 0.5:  # nose-poke wall
        a, b = segs[(int(rng.integers(4)))]
        n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        for f in np.linspace(0.2, 0.8, int(rng.integers(3, 6))):
            p = a + f * (b - a)
            shapes["cylinder"].append(rod([*p, 0.03], [*(p + n * 0.015), 0.03], 0.012))
    if rng.random() < 0.5:  # the sound-attenuating cabinet around the chamber
        gap = rng.uniform(0.05, 0.2)
        cab = _walls(_rectangle(lx / 2 + gap, ly / 2 + gap), np.array([h + rng.uniform(0.05, 0.3)]), 0.02, -0.1)[0]
        shapes["box"] += cab
    return TopArena("operant", shapes, Floor(), (_inset_rect(lx / 2, ly / 2, reach + 0.02),), segs, normals,
                    np.full(len(segs), h), math.hypot(lx, ly) / 2 + t)


def surroundings(rng: np.random.Generator, arena: TopArena, clutter: tuple[int, int], cables: tuple[int, int],
                 table_at: float) -> Shapes:
    """A table under the arena (top at ``table_at``), the lab floor below it, equipment boxes and
    cables on the table outside the arena's footprint, some taller than its walls."""
    ext = arena.extent
    lo = rng.uniform(0.05, 0.6, 2) + ext
    hi = rng.uniform(0.05, 0.6, 2) + ext
    table = box([(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, table_at - 0.02], [lo[0] + hi[0], lo[1] + hi[1], 0.04])
    lab = box([0, 0, table_at - rng.uniform(0.6, 0.9)], [4.0, 4.0, 0.02])
    shapes: Shapes = {"box": [table, lab], "bar": []}
    top = float(arena.heights.max()) if len(arena.heights) else 0.1
    for _ in range(rng.integers(clutter[0], clutter[1] + 1)):
        size = np.array([*rng.uniform(0.05, 0.35, 2), rng.uniform(0.03, 1.6 * top)])
        where = _outside(rng, ext + np.linalg.norm(size[:2]) / 2 + 0.02, lo, hi)
        shapes["box"].append(box([*where, table_at + size[2] / 2], size, rng.uniform(0, np.pi)))
    for _ in range(rng.integers(cables[0], cables[1] + 1)):
        shapes["bar"] += _cable(rng, _outside(rng, ext + 0.03, lo, hi), table_at, rng.uniform(0.002, 0.005))
    return shapes


def _outside(rng: np.random.Generator, radius: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A point on the table at least ``radius`` from the arena's centre (near the edge if no room)."""
    for _ in range(20):
        p = rng.uniform(-lo, hi)
        if p @ p >= radius**2:
            return p
    a = rng.uniform(0, 2 * np.pi)
    return radius * np.array([math.cos(a), math.sin(a)])


def _cable(rng: np.random.Generator, start: np.ndarray, z: float, radius: float) -> list[np.ndarray]:
    """A cable lying on the table: a random walk of rods."""
    p, heading = np.array([*start, z + radius]), rng.uniform(0, 2 * np.pi)
    rods = []
    for _ in range(rng.integers(3, 9)):
        heading += rng.normal(0, 0.6)
        q = p + rng.uniform(0.04, 0.12) * np.array([math.cos(heading), math.sin(heading), 0.0])
        rods.append(rod(p, q, radius))
        p = q
    return rods


def rodent_arena(rng: np.random.Generator, kind: str, r: Rodent, reach: float) -> TopArena:
    """A mouse arena of ``kind`` with its surroundings (raised mazes and Barnes platforms stand over the lab floor)."""
    if kind in ("plus_maze", "y_maze", "barnes"):
        arena = barnes(rng, r, reach) if kind == "barnes" else maze(rng, r, reach, 4 if kind == "plus_maze" else 3)
        low = -arena.meta["elevation"]
        n = rng.integers(r.clutter[0], r.clutter[1] + 1)
        extra: Shapes = {"box": [box([*_outside(rng, arena.extent + 0.1, np.full(2, 1.0), np.full(2, 1.0)), low + s[2] / 2], s)
                                 for s in (np.array([*rng.uniform(0.1, 0.5, 2), rng.uniform(0.1, 0.6)]) for _ in range(n))]}
    else:
        arena = {"open_square": open_square, "open_round": open_round, "home_cage": home_cage, "operant": operant}[kind](rng, r, reach)
        extra = surroundings(rng, arena, r.clutter, r.cables, -0.012 if kind != "operant" else -0.06)
    return TopArena(arena.kind, merge(arena.shapes, extra), arena.floor, arena.regions, arena.walls, arena.normals,
                    arena.heights, arena.extent, arena.water, arena.meta)


# --- fish tanks ------------------------------------------------------------------------------------

def tank(rng: np.random.Generator, kind: str, p: Tank, reach: float) -> TopArena:
    """A rectangular or round tank: bottom, glass walls, maybe a rim, water, a heater and a tube."""
    size = rng.uniform(*p.size)
    h, t = rng.uniform(*p.wall_height), rng.uniform(*p.wall_thickness)
    if kind == "round_tank":
        outline = _circle(size / 2, max(16, int(np.pi * size / 0.01)))
        region = Region((0.0, 0.0), 0.0, (max(size / 2 - reach, 0.003), 0.0), disk=True)
    else:
        outline = _rectangle(size / 2, size / 2 * rng.uniform(0.6, 1.0))
        region = _inset_rect(*outline[2], reach)
    boxes, segs, normals = _walls(outline, np.array([h]), t, -0.006)
    half = np.abs(outline).max(0)
    shapes: Shapes = {"box": [box([0, 0, -0.003], [*(2 * half + 2 * t + 0.01), 0.006]), *boxes], "cylinder": [], "ball": [], "bar": []}
    if rng.random() < p.rim:
        rim_w = rng.uniform(0.005, 0.015) + t  # on top of the glass and beyond it
        shapes["box"] += _walls(outline, np.array([h + 0.003]), rim_w, h - 0.005)[0]
    if rng.random() < 0.3:  # gravel
        for _ in range(rng.integers(15, 40)):
            xy = rng.uniform(-1, 1, 2) * (half - 0.005)
            rad = rng.uniform(0.002, 0.006)
            shapes["ball"].append(ball([*xy, 0.0], [rad, rad, rad * 0.6]))
    if rng.random() < 0.3:  # a heater along a wall, from the bottom to above the rim
        w = int(rng.integers(len(segs)))
        foot = segs[w].mean(0) + normals[w] * 0.012
        shapes["cylinder"].append(rod([*foot, 0.01], [*foot, h + 0.03], 0.008))
    if rng.random() < 0.3:  # an air tube hanging into the water
        p0 = rng.uniform(-0.5, 0.5, 2) * half
        shapes["bar"].append(rod([*p0, 0.02], [*(p0 + rng.normal(0, 0.02, 2)), h + 0.1], 0.002))
    level = h * rng.uniform(*p.water_level)
    water = None
    if rng.random() < p.water:
        k = 6
        lam = rng.uniform(0.004, 0.015, k)
        ang = rng.uniform(0, 2 * np.pi, k)
        waves = np.stack([2 * np.pi / lam * np.cos(ang), 2 * np.pi / lam * np.sin(ang), rng.uniform(0, 2 * np.pi, k)], 1)
        glare = rng.uniform(0.004, 0.015) if rng.random() < 0.5 else 0.0
        water = Water(outline, level, float(rng.uniform(*p.water_dropout)), waves, glare)
    arena = TopArena(kind, shapes, Floor(), (region,), segs, normals, np.full(len(segs), h),
                     float(np.linalg.norm(half)) + t, water, meta={"water_level": level})
    extra = surroundings(rng, arena, p.clutter, (0, 1), -0.006)
    return TopArena(kind, merge(shapes, extra), arena.floor, arena.regions, segs, normals, arena.heights,
                    arena.extent, water, arena.meta)


def top_arena(rng: np.random.Generator, kind: str, r: Rodent, p: Tank, reach: float) -> TopArena:
    """Any arena seen from above, by kind."""
    if kind in RODENT:
        return rodent_arena(rng, kind, r, reach)
    if kind in FISH:
        return tank(rng, kind, p, reach)
    raise ValueError(f"arena kind {kind!r} is not seen from above; expected one of {', '.join(RODENT + FISH)}")


# --- the camera over an arena ----------------------------------------------------------------------

def look_at(point: np.ndarray, direction: np.ndarray, distance: float, roll: float) -> np.ndarray:
    """Camera <- arena (4, 4) of a camera ``distance`` from ``point`` (3,) along its optical axis
    ``direction`` (3,), turned by ``roll`` about it (OpenCV axes: x right, y down, z forward)."""
    z = direction / np.linalg.norm(direction)
    a = np.array([math.cos(roll), math.sin(roll), 0.0])
    x = a - (a @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, math.cos(roll), math.sin(roll)]) - z[1] * z
    x /= np.linalg.norm(x)
    rot = np.stack([x, cross(z, x), z], 1)  # arena <- camera
    centre = point - distance * z
    m = np.eye(4)
    m[:3, :3] = rot.T
    m[:3, 3] = -rot.T @ centre
    return m


def camera_pose(rng: np.random.Generator, arena: TopArena, distance: tuple[float, float], tilt_deg: float,
                look: np.ndarray | None = None) -> np.ndarray:
    """Camera <- arena (4, 4): the optical axis meets the floor at ``look`` (x, y) (default: near the
    arena's centre) at a distance drawn from ``distance``, up to ``tilt_deg`` from straight down."""
    if look is None:
        look = rng.uniform(-0.15, 0.15, 2) * arena.extent
    point = np.array([*look, float(arena.floor.height(look))])
    tilt = math.radians(tilt_deg) * math.sqrt(rng.random())
    az = rng.uniform(0, 2 * np.pi)
    direction = np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), -math.cos(tilt)])
    return look_at(point, direction, rng.uniform(*distance), rng.uniform(0, 2 * np.pi))


def sample_spot(rng: np.random.Generator, arena: TopArena) -> tuple[np.ndarray, float]:
    """A free floor position (x, y) and a heading (radians) for the object's forward axis."""
    areas = np.array([reg.area for reg in arena.regions])
    reg = arena.regions[int(rng.choice(len(areas), p=areas / areas.sum()))]
    if reg.disk:
        rad, a = reg.half[0] * math.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
        xy = np.asarray(reg.center) + rad * np.array([math.cos(a), math.sin(a)])
    else:
        local = rng.uniform(-1, 1, 2) * reg.half
        xy = np.asarray(reg.center) + rot_z(reg.angle)[:2, :2] @ local
    if reg.aligned:
        heading = reg.angle + (np.pi if rng.random() < 0.5 else 0.0) + rng.normal(0, math.radians(12))
    else:
        heading = rng.uniform(0, 2 * np.pi)
    return xy, float(heading)


def wall_spot(rng: np.random.Generator, arena: TopArena, reach: float) -> tuple[np.ndarray, float, int]:
    """A position beside a wall (its index), the heading along it (or facing it, one time in five)."""
    lengths = np.linalg.norm(arena.walls[:, 1] - arena.walls[:, 0], axis=1)
    w = int(rng.choice(len(lengths), p=lengths / lengths.sum()))
    a, b = arena.walls[w]
    d = (b - a) / lengths[w]
    xy = a + d * rng.uniform(0.15, 0.85) * lengths[w] + arena.normals[w] * 0.3 * reach
    if rng.random() < 0.2:
        heading = math.atan2(-arena.normals[w][1], -arena.normals[w][0]) + rng.normal(0, 0.3)
    else:
        heading = math.atan2(d[1], d[0]) + (np.pi if rng.random() < 0.5 else 0.0) + rng.normal(0, 0.2)
    return xy, float(heading), w


# --- hand scenes (camera frame) --------------------------------------------------------------------

@dataclass(frozen=True)
class Gravity:
    """Directions in the camera frame of a camera pitched down at a desk: ``down`` (gravity),
    ``ahead`` (level, away from the camera) and ``upright`` (3, 3): box axes x side, y ahead, z up."""

    down: np.ndarray
    ahead: np.ndarray
    upright: np.ndarray


def gravity(rng: np.random.Generator, hs: HandScene) -> Gravity:
    pitch = math.radians(rng.uniform(*hs.camera_pitch_deg))
    down = np.array([0.0, math.cos(pitch), math.sin(pitch)])
    ahead = np.array([0.0, -math.sin(pitch), math.cos(pitch)])
    return Gravity(down, ahead, np.stack([np.array([1.0, 0, 0]), ahead, -down], 1))


def arm_bend(rng: np.random.Generator, bg: Background) -> np.ndarray:
    """(3, 3): the forearm's bend away from the root link's -y axis (drawn once per arm)."""
    return Rotation.from_rotvec(np.radians(bg.arm_bend_deg) * rng.uniform(-1, 1, 3) * np.array([1, 0.3, 1])).as_matrix()


def forearm(bg: Background, root: np.ndarray, scale: float, bend: np.ndarray, radius: float) -> tuple[Shapes, np.ndarray]:
    """A forearm (cylinder) leaving the root link (4, 4) away from the camera, and a wrist; returns
    the shapes and the elbow point."""
    axis = root[:3, :3] @ bend @ root[:3, :3].T @ -root[:3, 1]
    axis = axis + np.array([0.0, 0.0, max(0.0, 0.3 - axis[2])])  # the hand stays the nearest thing
    axis /= np.linalg.norm(axis)
    start = root[:3, :3] @ (scale * np.array(bg.arm_start)) + root[:3, 3]
    rad = scale * radius
    elbow = start + axis * bg.arm_length
    return {"cylinder": [rod(start, elbow, rad)], "sphere": [ball(start + axis * 0.01, rad * 1.1)]}, elbow


def torso(rng: np.random.Generator, hs: HandScene, g: Gravity, elbow: np.ndarray, target: np.ndarray) -> tuple[Shapes, np.ndarray]:
    """Torso and head of the person behind the hand; returns them and the shoulder point."""
    depth = target[2] + rng.uniform(*hs.body_distance)
    centre = np.array([elbow[0] + rng.uniform(-0.25, 0.25), elbow[1] + rng.uniform(-0.05, 0.25), max(depth, elbow[2] + 0.08)])
    size = np.array([rng.uniform(0.3, 0.45), rng.uniform(0.18, 0.25), rng.uniform(0.45, 0.65)])
    turn = Rotation.from_rotvec(-g.down * rng.normal(0, 0.3)).as_matrix() @ g.upright
    shoulder = centre + turn @ np.array([np.sign(elbow[0] - centre[0]) * size[0] * 0.45, 0, size[2] * 0.4])
    head = centre + turn @ np.array([0, 0, size[2] / 2 + 0.11])
    return {"box": [shape(turn, centre, size)], "sphere": [ball(head, [0.08, 0.09, 0.11])]}, shoulder


def desk(rng: np.random.Generator, hs: HandScene, g: Gravity, top: np.ndarray, target: np.ndarray) -> Shapes:
    """A table whose top passes through ``top``, with cups, bottles, books and balls away from the hand."""
    width, near, far = rng.uniform(1.0, 1.6), rng.uniform(0.1, 0.4), rng.uniform(0.5, 1.0)
    centre = top + g.down * 0.02 + g.ahead * (far - near) / 2 + rng.uniform(-0.2, 0.2) * g.upright[:, 0]
    shapes: Shapes = {"box": [shape(g.upright, centre, np.array([width, near + far, 0.04]))], "cylinder": [], "sphere": []}
    for _ in range(rng.integers(hs.objects[0], hs.objects[1] + 1)):
        for _try in range(10):
            spot = top + g.upright[:, 0] * rng.uniform(-0.5, 0.5) + g.ahead * rng.uniform(-near + 0.05, far - 0.05)
            flat = (spot - target) - ((spot - target) @ g.down) * g.down
            if np.linalg.norm(flat) > 0.14:
                break
        kind = rng.choice(["cup", "book", "bottle", "ball"])
        if kind in ("cup", "bottle"):
            h, rad = (rng.uniform(0.07, 0.14), rng.uniform(0.03, 0.05)) if kind == "cup" else (rng.uniform(0.15, 0.3), rng.uniform(0.025, 0.045))
            shapes["cylinder"].append(rod(spot, spot - g.down * h, rad))
        elif kind == "book":
            size = np.array([rng.uniform(0.12, 0.3), rng.uniform(0.1, 0.22), rng.uniform(0.01, 0.05)])
            turn = Rotation.from_rotvec(-g.down * rng.uniform(0, np.pi)).as_matrix() @ g.upright
            shapes["box"].append(shape(turn, spot - g.down * size[2] / 2, size))
        else:
            rad = rng.uniform(0.02, 0.06)
            shapes["sphere"].append(ball(spot - g.down * rad, rad))
    return shapes


def far_wall(rng: np.random.Generator, hs: HandScene, target: np.ndarray) -> Shapes:
    """The room's wall behind the scene, turned a little."""
    turn = Rotation.from_rotvec([0, rng.normal(0, 0.3), 0]).as_matrix()
    wall_z = target[2] + rng.uniform(*hs.wall_distance)
    return {"box": [shape(turn, np.array([target[0], target[1], wall_z]), np.array([6.0, 4.0, 0.05]))]}


def room(rng: np.random.Generator, hs: HandScene, g: Gravity, target: np.ndarray) -> Shapes:
    """A far wall, the floor and some furniture."""
    shapes = far_wall(rng, hs, target)
    wall_z = float(shapes["box"][0][2, 3])
    floor = target + g.down * rng.uniform(0.8, 1.3)
    shapes["box"].append(shape(g.upright, floor + g.down * 0.01 + g.ahead * 1.5, np.array([6.0, 6.0, 0.02])))
    for _ in range(rng.integers(hs.objects[0], hs.objects[1] + 1)):
        size = rng.uniform(0.3, 1.2, 3)
        spot = np.array([rng.uniform(-1.5, 1.5), 0.0, rng.uniform(target[2] + 0.5, wall_z)])
        spot = spot + ((floor - spot) @ g.down) * g.down - g.down * size[2] / 2
        shapes["box"].append(shape(g.upright, spot, size))
    return shapes


def held_object(rng: np.random.Generator, palm: np.ndarray, palm_side: np.ndarray, scale: float) -> Shapes:
    """A ball, can or box against the palm (``palm`` point, ``palm_side`` unit vector, camera frame)."""
    size = rng.uniform(0.02, 0.045)
    where = palm + palm_side * (size + 0.012 * scale)
    kind = str(rng.choice(["sphere", "cylinder", "box"]))
    rot = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    dims = np.array([size, size, size * rng.uniform(1.0, 3.0)]) * (np.array([2, 2, 1]) if kind == "box" else 1)
    return {kind: [shape(rot, where, dims)]}


def hand_scene(rng: np.random.Generator, kind: str, hs: HandScene, bg: Background, target: np.ndarray,
               root: np.ndarray | None = None, scale: float = 1.0, vertices: np.ndarray | None = None,
               palm_side: np.ndarray | None = None, rest: bool = False) -> Shapes:
    """Everything around a hand at ``target`` (camera frame): a desk below it (touching its lowest
    vertex when ``rest``) or a room; when the hand is there (``root``, ``vertices`` given) also the
    forearm, the body behind it and maybe a held object (against ``palm_side``)."""
    g = gravity(rng, hs)
    shapes: Shapes = {}
    if root is not None:
        arm, elbow = forearm(bg, root, scale, arm_bend(rng, bg), rng.uniform(*bg.arm_radius))
        shapes = merge(shapes, arm)
        if rng.random() < hs.body:
            body, shoulder = torso(rng, hs, g, elbow, target)
            shapes = merge(shapes, body, {"cylinder": [rod(elbow, shoulder, rng.uniform(0.035, 0.05))]})
        if palm_side is not None and rng.random() < hs.held:
            shapes = merge(shapes, held_object(rng, root[:3, 3], palm_side, scale))
    if kind == "desk":
        lowest = target + g.down * 0.05 if vertices is None else vertices[int(np.argmax(vertices @ g.down))]
        drop = 0.0 if rest else rng.uniform(*hs.table_drop)
        shapes = merge(shapes, desk(rng, hs, g, lowest + g.down * drop, target), far_wall(rng, hs, target))
    elif kind == "room":
        shapes = merge(shapes, room(rng, hs, g, target))
    else:
        raise ValueError(f"arena kind {kind!r} is not a hand scene; expected one of {', '.join(HAND)}")
    return shapes
