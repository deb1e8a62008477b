"""Random shape, pose and camera-relative placement of a skeleton. Randomness comes in as a
``numpy.random.Generator``; the functions are pure otherwise."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from skeletons import Skeleton
from synth.camera import Intrinsics, project
from synth.settings import Placement, PosePrior, SynthSettings

# Camera-from-object rotation at zero angles: object +x -> image right, +y -> image up,
# +z (dorsal side, palm) -> towards the camera.
_FACING = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Draw:
    """The random choices of one candidate sample (before rendering decides to keep it)."""

    q: np.ndarray  # (D,) joint values
    scale: float  # global size factor
    bones: np.ndarray  # (T,) bone-length factors, bone parent(t) -> t
    rotation: np.ndarray  # (3, 3) camera-from-object
    target: np.ndarray  # (3,) where the keypoint centroid goes, camera frame, metres


def sample_q(rng: np.random.Generator, skel: Skeleton, prior: PosePrior) -> np.ndarray:
    """Joint values within limits (see :class:`PosePrior`)."""
    lo, hi = skel.limits[:, 0].numpy(), skel.limits[:, 1].numpy()
    if rng.random() < prior.uniform:
        return rng.uniform(lo, hi)
    z = rng.standard_normal(len(lo))
    last: dict[str, float] = {}
    for d, name in enumerate(skel.dof_names):  # AR(1) along joints of the same kind
        kind = name.rsplit("_", 1)[-1]
        if kind in last:
            z[d] = prior.rho * last[kind] + math.sqrt(1 - prior.rho**2) * z[d]
        last[kind] = z[d]
    mid = np.clip(0.0, lo, hi)
    return np.clip(mid + prior.sigma * (hi - lo) / 2 * z, lo, hi)


def sample_rotation(rng: np.random.Generator, view: str, p: Placement) -> np.ndarray:
    """Camera-from-object rotation for a top-mounted or a front-facing camera."""
    if view == "top":
        yaw = rng.uniform(-p.yaw / 2, p.yaw / 2)
        tilt_axis = rng.uniform(0, 2 * math.pi)
        tilt = math.radians(p.tilt) * math.sqrt(rng.random())
        spin = Rotation.from_euler("z", yaw, degrees=True)
        lean = Rotation.from_rotvec(tilt * np.array([math.cos(tilt_axis), math.sin(tilt_axis), 0.0]))
        return (lean * spin).as_matrix() @ _FACING
    angles = front_angles(rng, p)
    return front_rotation(angles[0], angles[1:], rng.random() < p.flip)


def front_angles(rng: np.random.Generator, p: Placement) -> np.ndarray:
    """A front view's in-plane roll and out-of-plane turns about x and y (3,) degrees, drawn from the prior."""
    return np.r_[rng.uniform(-p.roll / 2, p.roll / 2), rng.uniform(-p.turn, p.turn, 2)]


def front_rotation(roll_deg: float, turn_deg: Sequence[float], flip: bool) -> np.ndarray:
    """Camera-from-object rotation (3, 3) of a front view: in-plane ``roll_deg``, out-of-plane turns
    about x and y (``turn_deg``), the object's back towards the camera when ``flip``."""
    turn = Rotation.from_euler("xy", turn_deg, degrees=True)
    back = Rotation.from_euler("y", 180 if flip else 0, degrees=True)
    return (Rotation.from_euler("z", roll_deg, degrees=True) * turn).as_matrix() @ _FACING @ back.as_matrix()


def sample_target(rng: np.random.Generator, k: Intrinsics, distance: tuple[float, float], margin_px: float) -> np.ndarray:
    """A camera-frame point at a random distance that projects at least ``margin_px`` inside the frame."""
    z = rng.uniform(*distance)
    mx, my = min(margin_px, k.width / 2 - 1), min(margin_px, k.height / 2 - 1)
    u, v = rng.uniform(mx, k.width - 1 - mx), rng.uniform(my, k.height - 1 - my)
    return np.array([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z])


def sample_shape(rng: np.random.Generator, skel: Skeleton, s: SynthSettings) -> tuple[np.ndarray, float, np.ndarray]:
    """Joint values (D,), global scale and bone factors (T,), in that order of random draws."""
    q = sample_q(rng, skel, s.pose)
    scale = rng.uniform(*s.scale)
    bones = np.clip(1 + s.bone_jitter * rng.standard_normal(skel.num_keypoints), 0.7, 1.3)
    return q, float(scale), bones


def sample_draw(rng: np.random.Generator, skel: Skeleton, s: SynthSettings, k: Intrinsics) -> Draw:
    """One candidate: pose, shape and placement, in that order of random draws."""
    q, scale, bones = sample_shape(rng, skel, s)
    rotation = sample_rotation(rng, s.camera.view, s.placement)
    z_near = s.camera.distance[0]
    margin = 0.5 * s.crop_margin * k.fx * s.cube_mm / 1000 / z_near
    target = sample_target(rng, k, s.camera.distance, margin)
    return Draw(q, float(scale), bones, rotation, target)


def rotvec(v: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of angle |v| about v (Rodrigues); cheaper than scipy for one matrix."""
    angle = math.sqrt(float(v @ v))
    if angle < 1e-12:
        return np.eye(3)
    x, y, z = v / angle
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def align(up: np.ndarray) -> np.ndarray:
    """(3, 3): the smallest rotation taking +z to the unit vector ``up``."""
    axis = np.array([-up[1], up[0], 0.0])  # z x up
    s = math.hypot(up[0], up[1])
    if s < 1e-9:
        return np.eye(3) if up[2] > 0 else np.diag([1.0, -1.0, -1.0])
    return rotvec(axis / s * math.atan2(s, float(up[2])))


def on_floor_rotation(rng: np.random.Generator, p: Placement, normal: np.ndarray, heading: float,
                      rear_deg: float = 0.0) -> np.ndarray:
    """Arena-from-object rotation (3, 3) of an object standing on a floor with upward ``normal``:
    forward (+x) along ``heading``, dorsal (+z) up, leaning up to ``p.tilt`` degrees, and rearing
    (nose up about its own y axis) by ``rear_deg``."""
    tilt_axis = rng.uniform(0, 2 * math.pi)
    tilt = math.radians(p.tilt) * math.sqrt(rng.random())
    lean = rotvec(tilt * np.array([math.cos(tilt_axis), math.sin(tilt_axis), 0.0]))
    rear = rotvec(np.array([0.0, -math.radians(rear_deg), 0.0]))
    return align(normal) @ rotvec(np.array([0.0, 0.0, heading])) @ lean @ rear


def snap_along(vertices: np.ndarray, point: np.ndarray, normal: np.ndarray, gap: float) -> np.ndarray:
    """The shift (3,) along ``normal`` that leaves the vertices (N, 3) at least ``gap`` above the
    plane through ``point`` with that normal, the nearest one exactly ``gap`` (a floor, a wall face)."""
    return (gap - float(((vertices - point) @ normal).min())) * normal


def pan_to_edge(rng: np.random.Generator, k: Intrinsics, points: np.ndarray) -> np.ndarray:
    """A shift (3,) parallel to the image plane that puts a random frame edge across the camera-frame
    ``points`` (N, 3), the object's keypoints: the edge falls between their pixels (within the middle
    80% of their spread), so some leave the view and some stay, and every frame drawn as partly out
    of view is one. Shifting the object's centre to near an edge instead left all of its keypoints
    outside in about four draws of five, which were then drawn again, leaving such frames at a
    third to a half of the share asked for."""
    uv = project(k, points)
    edge = int(rng.integers(4))
    axis = edge // 2  # 0: left/right (u), 1: top/bottom (v)
    lo, hi = float(uv[:, axis].min()), float(uv[:, axis].max())
    cut = lo + (hi - lo) * rng.uniform(0.1, 0.9)
    size = (k.width, k.height)[axis]
    delta_px = (-0.5 - cut) if edge % 2 == 0 else (size - 0.5 - cut)
    z = float(np.mean(points[:, 2]))
    d = np.zeros(3)
    d[axis] = delta_px * z / (k.fx, k.fy)[axis]
    return d


def link_offset_scale(skel: Skeleton, scale: np.ndarray, bones: np.ndarray) -> np.ndarray:
    """Per-link factor on joint-origin translations (..., L): global scale times the bone factor of
    the keypoint that the link's joint leads to (its own, or the next one down a single chain)."""
    kp_of_link = _bone_of_link(skel)
    factor = np.where(kp_of_link >= 0, bones[..., np.maximum(kp_of_link, 0)], 1.0)
    return np.asarray(scale)[..., None] * factor


def _bone_of_link(skel: Skeleton) -> np.ndarray:
    tree = skel.links.tree
    kids: dict[int, list[int]] = {}
    for i, p in enumerate(tree.parents):
        kids.setdefault(p, []).append(i)
    kp = {link: t for t, link in enumerate(skel.keypoint_link_index())}
    out = np.full(len(tree.parents), -1)
    for link in range(len(tree.parents)):
        node = link
        while node not in kp and len(kids.get(node, [])) == 1:
            node = kids[node][0]
        out[link] = kp.get(node, -1)
    return out
