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
from skeletons.sidecar import Camera

NoiseModel = Literal["structured_light", "light_field", "none"]
BackgroundKind = Literal["none", "cage", "tank", "arm"]


def _check_range(name: str, pair: tuple[float, float], strict: bool = True) -> None:
    """A (lo, hi) setting: lo < hi (or lo <= hi when not ``strict``), else a one-line error."""
    lo, hi = pair
    if not (lo < hi if strict else lo <= hi):
        raise ValueError(f"{name}={list(pair)}: expected [lo, hi] with lo {'<' if strict else '<='} hi")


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


def default_camera(skel: Skeleton) -> Camera:
    """A camera that frames the skeleton's home extent to about 40% of a 640 x 480 frame."""
    extent = float((skel.home.max(0).values - skel.home.min(0).values).norm()) or 0.1
    extent = max(extent, 0.02)
    distance = 575.8 * extent / (0.4 * 480)
    return Camera(distance=(0.9 * distance, 1.1 * distance), view="front")


def settings_for(skel: Skeleton, overrides: list[str] | tuple[str, ...] = ()) -> SynthSettings:
    """Defaults <- sidecar (camera, cube_mm, synth section) <- ``key=value`` overrides, validated
    (:class:`skeletons.config.ConfigError` naming the key, the value and what was expected)."""
    raw: dict[str, Any] = dict(skel.sidecar.synth)
    camera = skel.sidecar.camera or default_camera(skel)
    raw["camera"] = {**dataclasses.asdict(camera), **raw.get("camera", {})}
    if skel.sidecar.cube_mm is not None:
        raw.setdefault("cube_mm", skel.sidecar.cube_mm)
    else:
        extent = float((skel.home.max(0).values - skel.home.min(0).values).norm())
        raw.setdefault("cube_mm", max(1150.0 * extent, 30.0))  # the home pose spans most of the cube
    raw = merge(raw, parse_overrides(list(overrides)))
    return load(SynthSettings, raw, f"{skel.sidecar.path or skel.urdf_path} synth settings")
