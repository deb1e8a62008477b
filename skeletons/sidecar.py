"""The sidecar YAML beside a URDF: what URDF cannot say (keypoints, subsets, camera, crop cube).

``robot.urdf`` pairs with ``robot.yaml``. Every key is optional; unknown top-level keys are
errors. The ``synth`` section is kept as a mapping for the data generator to validate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from skeletons.config import STRICT, ConfigError, NonNegativeFloat, PositiveFloat, PositiveInt, load
from skeletons.urdf import URDFError

_KEYS = {"keypoints", "subsets", "camera", "cube_mm", "crop", "synth", "description"}


@dataclass(frozen=True)
class Camera:
    """Pinhole depth camera (OpenCV convention) and where the object sits in front of it.

    view: "top" (looking down on the object's dorsal +z) or "front" (the object faces it).
    distance: range of object distances from the camera, metres.
    """

    __pydantic_config__ = STRICT
    width: PositiveInt = 640
    height: PositiveInt = 480
    fx: PositiveFloat = 575.8
    fy: PositiveFloat = 575.8
    cx: float = 320.0
    cy: float = 240.0
    view: Literal["top", "front"] = "front"
    distance: tuple[PositiveFloat, PositiveFloat] = (0.5, 0.8)
    sensor: str = "structured_light"

    def __post_init__(self) -> None:
        if not self.distance[0] <= self.distance[1]:
            raise ValueError(f"camera.distance={list(self.distance)}: expected [near, far] metres with near <= far")


@dataclass(frozen=True)
class Crop:
    """Which pixels of the cube are the object: the points ``floor_band`` (lo, hi) mm above the fitted
    floor (top views: cage floor, tank bottom), else depth within ``gate_mm`` of the nearest pixel
    (front views; 0: half the cube)."""

    __pydantic_config__ = STRICT
    floor_band: tuple[NonNegativeFloat, PositiveFloat] | None = None
    gate_mm: NonNegativeFloat = 0.0

    def __post_init__(self) -> None:
        if self.floor_band is not None and not self.floor_band[0] < self.floor_band[1]:
            raise ValueError(f"crop.floor_band={list(self.floor_band)}: expected [lo, hi] mm above the floor with lo < hi")


@dataclass(frozen=True)
class Sidecar:
    """Parsed sidecar; None means "derive from the URDF"."""

    keypoints: dict[str, str] | None = None  # keypoint name -> link, kinematic order
    subsets: dict[str, list[str]] = field(default_factory=dict)
    camera: Camera | None = None
    cube_mm: float | None = None
    crop: Crop | None = None
    synth: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


def _fail(path: Path, msg: str) -> URDFError:
    return URDFError(f"{path}: {msg}")


def _section(cls: type, path: Path, key: str, raw: Any):
    try:
        return load(cls, raw, f"{path}: {key}")
    except ConfigError as e:
        raise URDFError(str(e)) from None


def load_sidecar(urdf_path: Path) -> Sidecar:
    """Read ``<urdf stem>.yaml`` beside the URDF, or return an empty sidecar."""
    path = urdf_path.with_suffix(".yaml")
    if not path.is_file():
        return Sidecar()
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise _fail(path, f"invalid YAML: {str(e).splitlines()[0]}") from None
    if not isinstance(raw, dict):
        raise _fail(path, "expected a mapping at the top level")
    unknown = sorted(set(raw) - _KEYS)
    if unknown:
        raise _fail(path, f"unknown keys {unknown}; expected some of {sorted(_KEYS)}")
    kps = raw.get("keypoints")
    if isinstance(kps, list):
        kps = {str(k): str(k) for k in kps}
    elif kps is not None and not isinstance(kps, dict):
        raise _fail(path, "keypoints must be a list of link names or a mapping name -> link")
    subsets = {str(k): [str(x) for x in v] for k, v in (raw.get("subsets") or {}).items()}
    return Sidecar(
        keypoints=None if kps is None else {str(k): str(v) for k, v in kps.items()},
        subsets=subsets,
        camera=None if "camera" not in raw else _section(Camera, path, "camera", raw["camera"]),
        crop=None if "crop" not in raw else _section(Crop, path, "crop", raw["crop"]),
        cube_mm=None if raw.get("cube_mm") is None else float(raw["cube_mm"]),
        synth=dict(raw.get("synth") or {}),
        path=path,
    )
