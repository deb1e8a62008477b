"""Generator settings: defaults, then the sidecar's ``synth`` section, then command-line overrides.

Every setting that shapes a sample lives here and is written into the split's manifest.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from skeletons import Skeleton
from skeletons.config import (
    STRICT,
    Bool,
    Float,
    Fraction,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    load,
    merge,
    parse_overrides,
)
from skeletons.derive import default_camera, default_cube_mm
from skeletons.sidecar import Camera
from synth.cameras import CAMERAS

NoiseModel = Literal["structured_light", "light_field", "tof", "active_stereo", "none"]
BackgroundKind = Literal["none", "cage", "tank", "arm", "arena"]
# Arenas as labs build them (synth/arenas.py): mouse, fish tanks, hand scenes.
ArenaKind = Literal["open_square", "open_round", "plus_maze", "y_maze", "home_cage", "operant",
                    "tank", "round_tank", "desk", "room", "barnes"]
# A camera preset of synth/cameras.py, the sidecar's own camera, or "auto" (the sidecar's, plus the
# Kinect v2 and RealSense presets unless the sidecar's sensor is a light-field camera).
CameraName = Literal[("sidecar", "auto", *CAMERAS)]


def _check_range(name: str, pair: tuple[float, float], strict: bool = True) -> None:
    """A (lo, hi) setting: lo < hi (or lo <= hi when not ``strict``), else a one-line error."""
    lo, hi = pair
    if not (lo < hi if strict else lo <= hi):
        raise ValueError(f"{name}={list(pair)}: expected [lo, hi] with lo {'<' if strict else '<='} hi")


def _check_ranges(settings: Any, prefix: str) -> None:
    """Every (lo, hi) tuple field of a settings dataclass: lo <= hi."""
    for f in dataclasses.fields(settings):
        if isinstance(getattr(settings, f.name), tuple):
            _check_range(f"{prefix}.{f.name}", getattr(settings, f.name), strict=False)


@dataclass(frozen=True)
class PosePrior:
    """Joint values: with probability ``uniform`` uniform within limits, else a Gaussian around
    the zero pose with std ``sigma`` x half-range, correlated ``rho`` between consecutive joints
    of the same kind (name suffix, e.g. ``_yaw``), clipped to the limits."""

    __pydantic_config__ = STRICT
    sigma: NonNegativeFloat = 0.4
    rho: Fraction = 0.6
    uniform: Fraction = 0.15


@dataclass(frozen=True)
class Placement:
    """Object placement relative to the camera (degrees). ``top``: yaw about the camera axis over
    ``yaw``, tilt up to ``tilt``; ``front``: in-plane roll over ``roll``, out-of-plane up to ``turn``."""

    __pydantic_config__ = STRICT
    yaw: NonNegativeFloat = 360.0
    tilt: NonNegativeFloat = 15.0
    roll: NonNegativeFloat = 120.0
    turn: NonNegativeFloat = 50.0
    flip: Fraction = 0.0  # probability of showing the object's back (front view)


@dataclass(frozen=True)
class Noise:
    """Depth sensor model. ``structured_light`` follows Nguyen, Izadi and Lovell (2012) and the
    Kinect's disparity quantisation; ``light_field`` is smooth but coarse; ``none`` is clean."""

    __pydantic_config__ = STRICT
    model: NoiseModel = "structured_light"
    axial: tuple[NonNegativeFloat, NonNegativeFloat, Float] = (0.0012, 0.0019, 0.4)  # sigma_z = a + b (z - c)^2, metres
    lateral_px: NonNegativeFloat = 0.8
    baseline: PositiveFloat = 0.075
    sensor_focal: PositiveFloat = 580.0
    disparity_step: NonNegativeFloat = 0.125  # pixels
    grazing_deg: NonNegativeFloat = 78.0  # dropout begins at this angle between ray and normal
    shadow: Bool = True
    dropout: Fraction = 0.004  # fraction of isolated missing pixels
    blobs: NonNegativeFloat = 0.5  # mean number of small missing blobs per crop
    range: tuple[PositiveFloat, PositiveFloat] = (0.35, 4.0)  # metres
    blur_px: NonNegativeFloat = 0.0
    step: NonNegativeFloat = 0.0  # metres, uniform depth quantisation (light field)
    # time of flight (Kinect v2): flying pixels at depth edges, multipath in concave corners, dark dropout
    tof_axial: tuple[NonNegativeFloat, NonNegativeFloat] = (0.0008, 0.0012)  # sigma_z = a + b z, metres
    flying: Fraction = 0.6  # fraction of depth-edge pixels that mix foreground and background depth
    flying_jump: PositiveFloat = 0.02  # metres: a step this large between neighbours is a depth edge
    multipath: NonNegativeFloat = 0.15  # gain on the local depth excess in concave corners
    dark: Fraction = 0.01  # fraction of surface too dark to return (smooth patches)
    # active stereo (RealSense D4xx): disparity noise, edge fattening, occlusion holes, left band
    stereo_baseline: PositiveFloat = 0.05  # metres
    subpixel: NonNegativeFloat = 0.08  # disparity noise, pixels rms: sigma_z = z^2 subpixel / (f b)
    fatten_px: NonNegativeFloat = 2.0  # nearer surfaces spread this far over farther ones at edges
    left_band: Bool = True  # no depth where the right imager does not overlap (f b / z pixels)

    def __post_init__(self) -> None:
        _check_range("noise.range", self.range)


@dataclass(frozen=True)
class Background:
    """Geometry around the object: ``cage`` (floor and walls), ``tank`` (bottom and walls),
    ``arm`` (forearm and clutter) or ``none``; ``floor_gap``: metres between object and floor."""

    __pydantic_config__ = STRICT
    kind: BackgroundKind = "none"
    floor_gap: tuple[NonNegativeFloat, NonNegativeFloat] = (0.0, 0.0)
    walls: Fraction = 0.5  # probability of walls near the object
    wall_distance: tuple[NonNegativeFloat, NonNegativeFloat] = (0.03, 0.12)  # metres from the object centre
    clutter: NonNegativeInt = 0  # at most this many shapes behind the object
    arm_start: tuple[Float, Float, Float] = (0.0, -0.045, 0.0)  # root-link frame, metres
    arm_radius: tuple[PositiveFloat, PositiveFloat] = (0.026, 0.034)
    arm_length: PositiveFloat = 0.26
    arm_bend_deg: NonNegativeFloat = 25.0

    def __post_init__(self) -> None:
        for name in ("floor_gap", "wall_distance", "arm_radius"):
            _check_range(f"background.{name}", getattr(self, name), strict=False)


@dataclass(frozen=True)
class Rodent:
    """Mouse arenas, metres and degrees. The floor lies ``floor_distance`` from the camera along its
    optical axis, tilted up to ``tilt_deg`` from straight down; wall tops are nearer than the floor."""

    __pydantic_config__ = STRICT
    floor_distance: tuple[PositiveFloat, PositiveFloat] = (0.5, 1.0)
    tilt_deg: NonNegativeFloat = 8.0
    wall_height: tuple[PositiveFloat, PositiveFloat] = (0.10, 0.40)
    wall_thickness: tuple[PositiveFloat, PositiveFloat] = (0.005, 0.02)
    open_size: tuple[PositiveFloat, PositiveFloat] = (0.30, 0.60)  # open field side, bucket diameter
    arm_length: tuple[PositiveFloat, PositiveFloat] = (0.25, 0.40)  # mazes
    arm_width: tuple[PositiveFloat, PositiveFloat] = (0.05, 0.08)
    elevation: tuple[PositiveFloat, PositiveFloat] = (0.4, 0.8)  # raised mazes above the lab floor
    open_arms: Fraction = 0.5  # probability that a plus maze has two open arms (elevated plus maze)
    cage_length: tuple[PositiveFloat, PositiveFloat] = (0.25, 0.36)  # home cage, width 0.55-0.7 of it
    chamber_size: tuple[PositiveFloat, PositiveFloat] = (0.20, 0.32)  # operant chamber
    bowl: Fraction = 0.15  # probability of a bowl-shaped floor (open fields)
    bowl_depth: tuple[PositiveFloat, PositiveFloat] = (0.01, 0.04)
    slope: Fraction = 0.15  # probability of a sloped floor
    slope_deg: tuple[NonNegativeFloat, NonNegativeFloat] = (1.0, 6.0)
    clutter: tuple[NonNegativeInt, NonNegativeInt] = (2, 8)  # tables, boxes, equipment outside the arena
    cables: tuple[NonNegativeInt, NonNegativeInt] = (0, 3)
    rear: Fraction = 0.1  # probability of a rearing mouse (single frames)
    rear_deg: tuple[NonNegativeFloat, NonNegativeFloat] = (25.0, 60.0)

    def __post_init__(self) -> None:
        _check_ranges(self, "arena.rodent")


@dataclass(frozen=True)
class Tank:
    """Fish tanks seen from above, metres: the bottom ``bottom_distance`` from the camera, glass walls,
    a rim, water up to ``water_level`` x the wall height; with probability ``water`` the sensor loses
    ``water_dropout`` of the water surface (no return, as real depth over water does)."""

    __pydantic_config__ = STRICT
    bottom_distance: tuple[PositiveFloat, PositiveFloat] = (0.28, 0.38)
    tilt_deg: NonNegativeFloat = 4.0
    size: tuple[PositiveFloat, PositiveFloat] = (0.08, 0.22)
    wall_height: tuple[PositiveFloat, PositiveFloat] = (0.05, 0.12)
    wall_thickness: tuple[PositiveFloat, PositiveFloat] = (0.003, 0.01)
    water_level: tuple[Fraction, Fraction] = (0.6, 0.95)
    water: Fraction = 0.3
    water_dropout: tuple[Fraction, Fraction] = (0.01, 0.1)
    rim: Fraction = 0.7
    clutter: tuple[NonNegativeInt, NonNegativeInt] = (0, 4)

    def __post_init__(self) -> None:
        _check_ranges(self, "arena.tank")


@dataclass(frozen=True)
class HandScene:
    """Around a front-view hand, metres: the forearm (``background.arm_*``), the body behind it, a
    table below it (``desk``) or a room's far wall (``room``), held and nearby objects."""

    __pydantic_config__ = STRICT
    table_drop: tuple[NonNegativeFloat, NonNegativeFloat] = (0.03, 0.30)  # palm to table top
    camera_pitch_deg: tuple[Float, Float] = (0.0, 35.0)  # the camera looks down at the desk
    body: Fraction = 0.85
    body_distance: tuple[PositiveFloat, PositiveFloat] = (0.20, 0.50)  # behind the hand
    held: Fraction = 0.25  # probability of an object in the hand
    objects: tuple[NonNegativeInt, NonNegativeInt] = (0, 5)
    wall_distance: tuple[PositiveFloat, PositiveFloat] = (1.2, 3.5)  # room: the far wall

    def __post_init__(self) -> None:
        _check_ranges(self, "arena.hand")


@dataclass(frozen=True)
class Arena:
    """``background.kind=arena``: each sample's arena is drawn from ``kinds`` (list fewer to hold a
    kind out of a split, e.g. train without mazes and test on them), with each family's settings."""

    __pydantic_config__ = STRICT
    kinds: tuple[ArenaKind, ...] = ("open_square", "open_round", "plus_maze", "y_maze", "home_cage", "operant")
    rodent: Rodent = field(default_factory=Rodent)
    tank: Tank = field(default_factory=Tank)
    hand: HandScene = field(default_factory=HandScene)
    reuse: PositiveInt = 8  # consecutive samples that share one drawn arena (each with its own camera pose)

    def __post_init__(self) -> None:
        if not self.kinds:
            raise ValueError("arena.kinds=[]: expected at least one arena kind")


@dataclass(frozen=True)
class Frames:
    """Full frames as labs record them: the camera (per sample for crops, per shard for full frames
    and sequences, whose frames stack into one array), and known fractions of frames without the
    object, partly out of view, or touching a wall (labelled ``present`` and ``status``)."""

    __pydantic_config__ = STRICT
    cameras: tuple[CameraName, ...] = ("auto",)
    absent: Fraction = 0.0
    partial: Fraction = 0.0
    touching: Fraction = 0.2
    # also store the same view without the object ("background", mm): an empty-arena frame with its own sensor
    # noise, as a lab records before the animal goes in, so that detection with a background can be measured
    background: bool = False

    def __post_init__(self) -> None:
        if not self.cameras:
            raise ValueError("frames.cameras=[]: expected at least one camera name")
        if self.absent + self.partial + self.touching > 1:
            raise ValueError(f"frames.absent + partial + touching = {self.absent + self.partial + self.touching}: "
                             "expected at most 1")


@dataclass(frozen=True)
class Sequences:
    """``frames > 0``: the split holds sequences of that many full frames with smooth motion (same
    arena and camera within a sequence; a sequence never spans shards); with probability ``absent``
    a sequence has a stretch without the object."""

    __pydantic_config__ = STRICT
    frames: NonNegativeInt = 0
    fps: PositiveFloat = 30.0
    absent: Fraction = 0.3
    speed: tuple[NonNegativeFloat, NonNegativeFloat] = (0.3, 2.5)  # body lengths per second, when moving

    def __post_init__(self) -> None:
        _check_range("sequence.speed", self.speed, strict=False)


@dataclass(frozen=True)
class SynthSettings:
    """Everything that shapes a labelled sample, besides the skeleton and the seed."""

    __pydantic_config__ = STRICT
    camera: Camera = field(default_factory=Camera)
    cube_mm: PositiveFloat = 200.0
    crop_px: PositiveInt = 128
    crop_margin: PositiveFloat = 1.25  # the crop spans margin x cube, room for re-centring
    scale: tuple[PositiveFloat, PositiveFloat] = (0.9, 1.1)
    bone_jitter: NonNegativeFloat = 0.06
    pose: PosePrior = field(default_factory=PosePrior)
    placement: Placement = field(default_factory=Placement)
    noise: Noise = field(default_factory=Noise)
    background: Background = field(default_factory=Background)
    arena: Arena = field(default_factory=Arena)
    frames: Frames = field(default_factory=Frames)
    sequence: Sequences = field(default_factory=Sequences)
    full_frame: Bool = False  # also store the full noisy frame (detection path of inference)
    roi_render: Bool = True  # False: render the full frame, then crop (the naive path, for benchmarks)
    min_fill: Fraction = 0.008  # least fraction of the crop that the object (within the cube) covers
    min_visible: Fraction = 0.3
    visible_tol_mm: PositiveFloat = 25.0
    shard_size: PositiveInt = 1000

    def __post_init__(self) -> None:
        _check_range("scale", self.scale, strict=False)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def settings_from_dict(raw: dict[str, Any], where: str) -> SynthSettings:
    """Settings from a (possibly partial) mapping such as a manifest's ``settings``."""
    return load(SynthSettings, raw, where)


def settings_for(skel: Skeleton, overrides: list[str] | tuple[str, ...] = ()) -> SynthSettings:
    """Defaults <- sidecar (camera, cube_mm, synth section) <- ``key=value`` overrides, validated
    (:class:`skeletons.config.ConfigError` naming the key, the value and what was expected)."""
    raw: dict[str, Any] = dict(skel.sidecar.synth)
    camera = skel.sidecar.camera or default_camera(skel)
    raw["camera"] = {**dataclasses.asdict(camera), **raw.get("camera", {})}
    raw.setdefault("cube_mm", skel.sidecar.cube_mm or default_cube_mm(skel))
    raw = merge(raw, parse_overrides(list(overrides)))
    return load(SynthSettings, raw, f"{skel.sidecar.path or skel.urdf_path} synth settings")
