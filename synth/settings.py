"""Generator settings: defaults, then the sidecar's ``synth`` section, then command-line overrides.

Every setting that shapes a sample lives here and is written into the split's manifest.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any

import yaml

from skeletons import Skeleton
from skeletons.sidecar import Camera


@dataclass(frozen=True)
class PosePrior:
    """Joint values: with probability ``uniform`` uniform within limits, else a Gaussian around
    the zero pose with std ``sigma`` x half-range, correlated ``rho`` between consecutive joints
    of the same kind (name suffix, e.g. ``_yaw``), clipped to the limits."""

    sigma: float = 0.4
    rho: float = 0.6
    uniform: float = 0.15


@dataclass(frozen=True)
class Placement:
    """Object placement relative to the camera (degrees). ``top``: yaw about the camera axis over
    ``yaw``, tilt up to ``tilt``; ``front``: in-plane roll over ``roll``, out-of-plane up to ``turn``."""

    yaw: float = 360.0
    tilt: float = 15.0
    roll: float = 120.0
    turn: float = 50.0
    flip: float = 0.0  # probability of showing the object's back (front view)


@dataclass(frozen=True)
class Noise:
    """Depth sensor model. ``structured_light`` follows Nguyen, Izadi and Lovell (2012) and the
    Kinect's disparity quantisation; ``light_field`` is smooth but coarse; ``none`` is clean."""

    model: str = "structured_light"
    axial: tuple[float, float, float] = (0.0012, 0.0019, 0.4)  # sigma_z = a + b (z - c)^2, metres
    lateral_px: float = 0.8
    baseline: float = 0.075
    sensor_focal: float = 580.0
    disparity_step: float = 0.125  # pixels
    grazing_deg: float = 78.0  # dropout begins at this angle between ray and normal
    shadow: bool = True
    dropout: float = 0.004  # fraction of isolated missing pixels
    blobs: float = 0.5  # mean number of small missing blobs per crop
    range: tuple[float, float] = (0.35, 4.0)  # metres
    blur_px: float = 0.0
    step: float = 0.0  # metres, uniform depth quantisation (light field)


@dataclass(frozen=True)
class Background:
    """Geometry around the object: ``cage`` (floor and walls), ``tank`` (bottom and walls),
    ``arm`` (forearm and clutter) or ``none``; ``floor_gap``: metres between object and floor."""

    kind: str = "none"
    floor_gap: tuple[float, float] = (0.0, 0.0)
    walls: float = 0.5  # probability of walls near the object
    wall_distance: tuple[float, float] = (0.03, 0.12)  # metres from the object centre
    clutter: int = 0  # at most this many shapes behind the object
    arm_start: tuple[float, float, float] = (0.0, -0.045, 0.0)  # root-link frame, metres
    arm_radius: tuple[float, float] = (0.026, 0.034)
    arm_length: float = 0.26
    arm_bend_deg: float = 25.0


@dataclass(frozen=True)
class SynthSettings:
    """Everything that shapes a labelled sample, besides the skeleton and the seed."""

    camera: Camera = field(default_factory=Camera)
    cube_mm: float = 200.0
    crop_px: int = 128
    crop_margin: float = 1.25  # the crop spans margin x cube, room for re-centring
    scale: tuple[float, float] = (0.9, 1.1)
    bone_jitter: float = 0.06
    pose: PosePrior = field(default_factory=PosePrior)
    placement: Placement = field(default_factory=Placement)
    noise: Noise = field(default_factory=Noise)
    background: Background = field(default_factory=Background)
    full_frame: bool = False  # also store the full noisy frame (detection path of inference)
    roi_render: bool = True  # False: render the full frame, then crop (the naive path, for benchmarks)
    min_fill: float = 0.008  # least fraction of the crop that the object (within the cube) covers
    min_visible: float = 0.3
    visible_tol_mm: float = 25.0
    shard_size: int = 1000

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _build(cls: type, raw: dict[str, Any], where: str) -> Any:
    """A frozen dataclass from a mapping, recursing into nested dataclasses; unknown keys fail."""
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown settings {unknown}; expected some of {sorted(known)}")
    vals = {}
    for key, value in raw.items():
        default = getattr(cls(), key)
        if dataclasses.is_dataclass(default):
            vals[key] = _build(type(default), {**dataclasses.asdict(default), **dict(value)}, f"{where}.{key}")
        elif isinstance(default, tuple):
            vals[key] = tuple(type(d)(v) for d, v in zip(default, value, strict=True))
        elif isinstance(default, bool):
            vals[key] = value if isinstance(value, bool) else str(value).lower() in ("1", "true", "yes")
        else:
            vals[key] = type(default)(value)
    return cls(**vals)


def settings_from_dict(raw: dict[str, Any], where: str) -> SynthSettings:
    """Settings from a (possibly partial) mapping such as a manifest's ``settings``."""
    return _build(SynthSettings, raw, where)


def _parse_override(text: str) -> tuple[list[str], Any]:
    key, sep, value = text.partition("=")
    if not sep:
        raise ValueError(f"override {text!r}: expected key=value, e.g. noise.model=none")
    return key.split("."), yaml.safe_load(value)


def default_camera(skel: Skeleton) -> Camera:
    """A camera that frames the skeleton's home extent to about 40% of a 640 x 480 frame."""
    extent = float((skel.home.max(0).values - skel.home.min(0).values).norm()) or 0.1
    extent = max(extent, 0.02)
    distance = 575.8 * extent / (0.4 * 480)
    return Camera(distance=(0.9 * distance, 1.1 * distance), view="front")


def settings_for(skel: Skeleton, overrides: list[str] = ()) -> SynthSettings:
    """Defaults <- sidecar (camera, cube_mm, synth section) <- ``key=value`` overrides."""
    raw: dict[str, Any] = dict(skel.sidecar.synth)
    camera = skel.sidecar.camera or default_camera(skel)
    raw["camera"] = {**dataclasses.asdict(camera), **raw.get("camera", {})}
    if skel.sidecar.cube_mm is not None:
        raw.setdefault("cube_mm", skel.sidecar.cube_mm)
    else:
        extent = float((skel.home.max(0).values - skel.home.min(0).values).norm())
        raw.setdefault("cube_mm", max(1150.0 * extent, 30.0))  # the home pose spans most of the cube
    for text in overrides:
        path, value = _parse_override(text)
        node = raw
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = value
    where = str(skel.sidecar.path or skel.urdf_path)
    try:
        return _build(SynthSettings, raw, where)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: bad synth settings: {e}") from None
