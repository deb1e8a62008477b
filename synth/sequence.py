"""Short sequences of full frames with smooth motion, as a recording makes them.

One arena and one camera per sequence (the camera is the shard's: a sequence never spans shards),
the object's shape fixed, its motion smooth: the mouse walks, turns, rears and grooms; the fish swims
with a travelling tail wave and bends into turns; the hand moves, turns and changes grip. Targets
change per behaviour segment and pass through two first-order filters, so speeds and joint values
are continuous and accelerations bounded. Some sequences lose the object for a stretch (present 0).
Every frame is kept: its status (ok, absent, partial, touching) is measured, not drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from synth import arenas
from synth.arenas import STATUS, TopArena
from synth.render import Frame, SampleMaker, Sensor, TopContext
from synth.sampling import Draw, align, front_angles, front_rotation, sample_draw, sample_q, sample_shape
from synth.settings import SynthSettings

RENDER_CHUNK = 8  # frames rendered per batch (full frames are large)
TAU = 0.25  # seconds: time constant of each of the two smoothing filters


@dataclass
class Smooth:
    """Two cascaded first-order filters: a target step becomes a C1 ramp (bounded acceleration)."""

    value: np.ndarray
    mid: np.ndarray

    @staticmethod
    def at(x) -> Smooth:
        x = np.asarray(x, float)
        return Smooth(x.copy(), x.copy())

    def step(self, target, a: float) -> np.ndarray:
        self.mid = self.mid + a * (np.asarray(target, float) - self.mid)
        self.value = self.value + a * (self.mid - self.value)
        return self.value


def absent_stretch(rng: np.random.Generator, n: int, p: float) -> tuple[int, int]:
    """Frames [a, b) without the object (a == b: none)."""
    if n < 8 or rng.random() >= p:
        return 0, 0
    length = int(rng.uniform(0.15, 0.4) * n)
    a = int(rng.integers(1, n - length))
    return a, a + length


def keyposes(rng: np.random.Generator, maker: SampleMaker, n: int, fps: float, every_s: float) -> np.ndarray:
    """Joint values (n, D) easing (smoothstep) between poses drawn from the prior every ``every_s``."""
    step = max(1, int(round(every_s * fps)))
    keys = np.stack([sample_q(rng, maker.skel, maker.s.pose) for _ in range(n // step + 2)])
    t = np.arange(n) / step
    i = t.astype(int)
    f = t - i
    w = (f * f * (3 - 2 * f))[:, None]
    return keys[i] * (1 - w) + keys[i + 1] * w


def _segments(rng: np.random.Generator, n: int, fps: float, kinds: dict[str, float]) -> list[str]:
    """A behaviour per frame: segments of 0.6-2 s drawn with the weights ``kinds``."""
    names, w = list(kinds), np.array(list(kinds.values()))
    out: list[str] = []
    while len(out) < n:
        out += [names[int(rng.choice(len(names), p=w / w.sum()))]] * max(1, int(rng.uniform(0.6, 2.0) * fps))
    return out[:n]


def _steer(heading: float, xy: np.ndarray, goal: np.ndarray) -> float:
    """Signed turn (radians) from ``heading`` towards ``goal``."""
    want = math.atan2(*(goal - xy)[::-1])
    return (want - heading + math.pi) % (2 * math.pi) - math.pi


def _in_arm(arena: TopArena, xy: np.ndarray) -> float | None:
    """The axis angle of the maze arm that ``xy`` lies in beyond the junction (an arm width from the
    centre), or None at the junction."""
    angles = np.array(arena.meta["arm_angles"])
    along = xy[0] * np.cos(angles) + xy[1] * np.sin(angles)
    i = int(np.argmax(along))
    return None if along[i] < arena.meta["arm_width"] else float(angles[i])


def _along_arm(arena: TopArena, xy: np.ndarray, heading: float, turn: float) -> float:
    """A maze walker's turn rate (rad/s): beyond the junction, towards the axis of the arm it is in, the
    nearer way along it (so a walk follows the arm, not into its side); at the junction ``turn`` itself."""
    axis = _in_arm(arena, xy)
    if axis is None:
        return turn
    return -3.0 * ((heading - axis + math.pi / 2) % math.pi - math.pi / 2)  # to the nearer of the axis' two ways


@dataclass
class _Room:
    """Where a top-view walker may be: the arena's free regions and the camera's view; in a maze, the
    arms' floor at the trunk's half-width from the walls, for the trunk's front and back as well."""

    maker: SampleMaker
    sensor: Sensor
    ctx: TopContext
    front: float
    back: float
    side: float

    @property
    def maze(self) -> bool:
        return "arm_angles" in self.ctx.arena.meta

    def ok(self, p: np.ndarray, tol: float = 0.01) -> bool:
        arena = self.ctx.arena
        inside = arenas.on_arms(arena, p, self.side) if self.maze else arena.inside(p, tol)
        return inside and self.maker._in_view(self.sensor.k, self.ctx, p)

    def fits(self, p: np.ndarray, heading: float) -> bool:
        u = np.array([math.cos(heading), math.sin(heading)])
        arena = self.ctx.arena
        return not self.maze or (arenas.on_arms(arena, p + self.front * u, self.side) and arenas.on_arms(arena, p - self.back * u, self.side))

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """A starting spot and heading where the body fits (the last of 50 draws if none does)."""
        for _ in range(50):
            xy, heading = arenas.sample_spot(rng, self.ctx.arena)
            if self.ok(xy) and self.fits(xy, heading):
                break
        return xy, heading


def _segment_goals(rng: np.random.Generator, b: str, s: SynthSettings, body: float,
                   gaps: tuple[float, float]) -> tuple[float, float, float, float]:
    """A behaviour segment's goals: turn (radians), speed (m/s), rear (degrees), height above the floor."""
    v = rng.uniform(*s.sequence.speed) * body
    turn = {"turn": rng.choice([-1, 1]) * math.radians(rng.uniform(90, 180))}.get(b, rng.normal(0, 0.6))
    speed = {"walk": v, "cruise": v, "burst": 2 * v, "turn": 0.15 * v}.get(b, 0.0)
    rear = rng.uniform(*s.arena.rodent.rear_deg) if b == "rear" else 0.0
    return turn, speed, rear, rng.uniform(min(gaps), max(gaps))


def _steering(room: _Room, xy: np.ndarray, heading: float, speed_now: float, goals: tuple[float, float], body: float,
              backing: bool, new_segment: bool) -> tuple[float, float, bool]:
    """This frame's turn and speed goals and whether the walker backs out of a maze arm: in an arm it follows
    the arm (at the junction the turn is free: that is where a mouse picks its next arm); about to leave the
    arena or the view it slows and turns towards the middle; at an arm's end too narrow to turn in it backs
    out until the junction or its next behaviour (a real mouse curls round; this body cannot)."""
    arena = room.ctx.arena
    goal_turn, goal_speed = goals
    if room.maze:
        goal_turn = _along_arm(arena, xy, heading, goal_turn)
    ahead = xy + 0.6 * max(speed_now, 0.3 * body) * np.array([math.cos(heading), math.sin(heading)])
    if not (room.ok(ahead) and room.fits(ahead, heading)):
        goal_turn = 3.0 * np.sign(_steer(heading, xy, np.zeros(2)) or 1.0)
        goal_speed = 0.2 * goals[1]
        backing = backing or not room.fits(xy, heading + 0.3 * np.sign(goal_turn))
    if backing and (_in_arm(arena, xy) is None or new_segment):
        backing = False
    if backing:
        goal_turn, goal_speed = _along_arm(arena, xy, heading, 0.0), -0.3 * body
    return goal_turn, goal_speed, backing


def _fish_tail(q: np.ndarray, yaw: list[int], lim: np.ndarray, phase: float, v: float, w: float, body: float) -> None:
    """A tail wave travelling backwards, stronger with speed (``v``), plus a bend into turns (``w``), in place."""
    j = np.linspace(0, 1, len(yaw))
    amp = 0.6 * j**1.5 * (0.3 + 0.7 * min(1.0, v / (2 * body)))
    q[yaw] = amp * np.sin(phase - 2 * math.pi * 0.9 * j) * lim[yaw, 1] + np.clip(w / 3, -1, 1) * 0.4 * lim[yaw, 1]


def _mouse_gait(q: np.ndarray, yaw: list[int], pitch: list[int], lim: np.ndarray, phase: float, v: float, body: float,
                bend: float, groom: float, t: int, dt: float) -> None:
    """Gait on the yaw joints while walking, a curled head while grooming (``groom`` in [0, 1]) at frame ``t``, in place."""
    q[yaw] += bend * 0.15 * min(1.0, v / body) * np.sin(phase + np.arange(len(yaw))) * lim[yaw, 1]
    head = pitch[: max(1, len(pitch) // 2)]
    q[head] += groom * (0.7 * lim[head, 1] + 0.05 * np.sin(2 * math.pi * 5 * t * dt))


def top_motion(rng: np.random.Generator, maker: SampleMaker, sensor: Sensor, ctx: TopContext, n: int,
               scale: float) -> dict[str, np.ndarray]:
    """Per frame: floor position (n, 2), heading (n,), rear angle (n,) degrees, joint values (n, D) and
    height above the floor (n,), for a mouse (walk, turn, rear, groom, still) or a fish (cruise,
    burst, glide, turn) in a top-view arena, kept inside its free regions and the camera's view."""
    s, arena = maker.s, ctx.arena
    fps, dt = s.sequence.fps, 1.0 / s.sequence.fps
    a = 1 - math.exp(-dt / TAU)
    fish = arenas.FAMILY[arena.kind] == "fish"
    body = maker.body * scale  # speeds are in body lengths per second
    kinds = ({"cruise": 0.5, "burst": 0.1, "glide": 0.2, "turn": 0.2} if fish else
             {"walk": 0.45, "turn": 0.2, "still": 0.1, "rear": 0.15, "groom": 0.1})
    behaviour = _segments(rng, n, fps, kinds)
    room = _Room(maker, sensor, ctx, *(scale * f for f in maker.footprint))
    xy, heading = room.start(rng)
    pitch = [i for i, d in enumerate(maker.skel.dof_names) if d.endswith("_pitch")]
    yaw = [i for i, d in enumerate(maker.skel.dof_names) if d.endswith("_yaw")]
    lim = maker.skel.limits.numpy()
    base = keyposes(rng, maker, n, fps, 1.0) * 0.5
    bend = 1.0  # a maze arm leaves the spine this share of its sideways bend: what the arm's width has room for
    if room.maze:
        bend = float(np.clip((arena.meta["arm_width"] / 2 - room.side) / (0.5 * room.front), 0.0, 1.0))
        base[:, yaw] *= bend
    gaps = maker.gap(rng, arena), maker.gap(rng, arena)
    state = Smooth.at([0.0, 0.0, 0.0, 0.0, gaps[0]])  # speed, turn rate, rear, groom, height
    phase, backing = 0.0, False
    out = {k: [] for k in ("xy", "heading", "rear", "q", "height")}
    for t in range(n):
        b = behaviour[t]
        new_segment = t > 0 and b != behaviour[t - 1]
        if t == 0 or new_segment:
            turn_goal, speed_goal, rear_goal, height_goal = _segment_goals(rng, b, s, body, gaps)
        goal_turn, goal_speed, backing = _steering(room, xy, heading, state.value[0], (turn_goal, speed_goal), body,
                                                   backing, new_segment)
        v, w, rear, groom, height = state.step([goal_speed, goal_turn, rear_goal, float(b == "groom"), height_goal], a)
        if room.fits(xy, heading + w * dt):  # in an arm a turn waits until the body fits (at the junction)
            heading += w * dt
        step = xy + v * dt * np.array([math.cos(heading), math.sin(heading)])
        xy = step if room.ok(step, 0.03) and room.fits(step, heading) else xy  # steering keeps it inside; this only stops runaways
        q = base[t].copy()
        if fish:
            phase += 2 * math.pi * float(np.clip(2 + 3 * v / body, 2, 8)) * dt
            _fish_tail(q, yaw, lim, phase, v, w, body)
        else:
            phase += 2 * math.pi * 3.0 * dt
            _mouse_gait(q, yaw, pitch, lim, phase, v, body, bend, groom, t, dt)
        out["xy"].append(xy.copy())
        out["heading"].append(heading)
        out["rear"].append(0.0 if fish else rear)
        out["q"].append(np.clip(q, lim[:, 0], lim[:, 1]))
        out["height"].append(height)
    return {k: np.asarray(v) for k, v in out.items()}


def top_sequence(rng: np.random.Generator, maker: SampleMaker, sensor: Sensor, arena: TopArena, n: int,
                 absent: tuple[int, int]) -> list[Frame]:
    """The frames of one sequence in a top-view arena, the camera fixed."""
    ctx = maker.top_context(rng, sensor, arena)
    _, scale, bones = sample_shape(rng, maker.skel, maker.s)
    m = top_motion(rng, maker, sensor, ctx, n, scale)
    draws = []
    for t in range(n):
        xy = m["xy"][t]
        normal = arena.floor.normal(xy)
        rot = align(normal) @ Rotation.from_euler("z", m["heading"][t]).as_matrix() @ \
            Rotation.from_euler("y", -m["rear"][t], degrees=True).as_matrix()
        floor = np.array([*xy, float(arena.floor.height(xy))])
        draws.append(Draw(m["q"][t], scale, bones, ctx.cam[:3, :3] @ rot, ctx.to_cam(floor)))
    frames = []
    for t, p in enumerate(maker.pose(draws)):
        p, verts = maker.settle(rng, p, ctx, -1, gap=float(m["height"][t]), rear=float(m["rear"][t]))
        present = not absent[0] <= t < absent[1]
        status = STATUS["ok"] if present else STATUS["absent"]
        if present:
            pts = np.linalg.solve(ctx.cam[:3, :3], (verts - ctx.cam[:3, 3]).T).T  # arena frame
            status = STATUS["touching"] if arena.wall_distance(pts) < 0.005 else status
        frames.append(maker.frame_top(rng, sensor, ctx, p if present else None, verts if present else None,
                                      status, p.draw.target))
    return frames


def hand_sequence(rng: np.random.Generator, maker: SampleMaker, sensor: Sensor, kind: str, n: int,
                  absent: tuple[int, int]) -> list[Frame]:
    """The frames of one hand sequence: the desk or room and the body fixed, the hand moving (its
    forearm, upper arm and held object with it) and turning between orientations drawn from the
    training prior (``placement``: a random walk on rotations drifted out of it within seconds,
    fingers pointing down from a forearm above, which no training frame shows)."""
    s = maker.s
    fps, dt = s.sequence.fps, 1.0 / s.sequence.fps
    a = 1 - math.exp(-dt / (2 * TAU))
    d0 = sample_draw(rng, maker.skel, s, sensor.k)
    q = keyposes(rng, maker, n, fps, 0.8)
    p = s.placement
    flip = bool(rng.random() < p.flip)  # palm or back to the camera, for the whole sequence
    move, turn = Smooth.at(np.zeros(3)), Smooth.at(front_angles(rng, p))
    goal_move, goal_turn, draws = np.zeros(3), turn.value, []
    for t in range(n):
        if t % int(0.7 * fps) == 0:
            goal_move = rng.normal(0, 0.06, 3) * [1, 1, 0.5]
            goal_turn = front_angles(rng, p)
        offset = move.step(goal_move, a)
        angles = turn.step(goal_turn, a)  # a blend of in-prior targets stays in the prior
        draws.append(Draw(q[t], d0.scale, d0.bones, front_rotation(angles[0], angles[1:], flip), d0.target + offset))
    posed = maker.pose(draws)
    g = arenas.gravity(rng, s.arena.hand)
    verts0 = maker.vertices(posed[0])
    if kind == "desk":
        lowest = verts0[int(np.argmax(verts0 @ g.down))]
        static = arenas.merge(arenas.desk(rng, s.arena.hand, g, lowest + g.down * rng.uniform(0.05, 0.3), d0.target),
                              arenas.far_wall(rng, s.arena.hand, d0.target))
    else:
        static = arenas.room(rng, s.arena.hand, g, d0.target)
    bend, radius = arenas.arm_bend(rng, s.background), rng.uniform(*s.background.arm_radius)
    _, elbow0 = arenas.forearm(s.background, posed[0].links[0], d0.scale, bend, radius)
    body, shoulder = arenas.torso(rng, s.arena.hand, g, elbow0, d0.target) if rng.random() < s.arena.hand.body else ({}, None)
    frames = []
    for t, p in enumerate(posed):
        present = not absent[0] <= t < absent[1]
        shapes = arenas.merge(static, body)
        verts = maker.vertices(p) if present else None
        if present:
            arm, elbow = arenas.forearm(s.background, p.links[0], d0.scale, bend, radius)
            shapes = arenas.merge(shapes, arm, {} if shoulder is None else {"cylinder": [arenas.rod(elbow, shoulder, 0.04)]})
        frames.append(Frame(sensor, p if present else None, verts, shapes, p.draw.target,
                            STATUS["ok"] if present else STATUS["absent"], arenas.KINDS.index(kind)))
    return frames


def sequences(maker: SampleMaker, rng: np.random.Generator, n: int, shard: int | None = None) -> list[dict[str, np.ndarray]]:
    """``n`` frames as sequences of ``sequence.frames`` (the last one cut short), each with its own
    arena, all seen by the camera of ``shard`` (:meth:`SampleMaker.shard_sensor`); labels gain
    ``sequence`` (an id) and ``frame``."""
    if maker.legacy:
        raise ValueError("sequence.frames > 0 needs background.kind=arena (an arena to move in)")
    length = maker.s.sequence.frames
    sensor = maker.shard_sensor(rng, shard)
    out: list[dict[str, np.ndarray]] = []
    while len(out) < n:
        m = min(length, n - len(out))
        seq_id = int(rng.integers(0, 2**62))
        arena = maker.new_arena(rng)
        gone = absent_stretch(rng, m, maker.s.sequence.absent)
        if isinstance(arena, TopArena):
            frames = top_sequence(rng, maker, sensor, arena, m, gone)
        else:
            frames = hand_sequence(rng, maker, sensor, arena, m, gone)
        for i in range(0, m, RENDER_CHUNK):
            chunk = frames[i : i + RENDER_CHUNK]
            for t, (f, r) in enumerate(zip(chunk, maker.render(chunk, full=True), strict=True)):
                sample = maker.label(rng, f, r, strict=False)
                sample["sequence"] = np.int64(seq_id)
                sample["frame"] = np.int32(i + t)
                out.append(sample)
    return out
