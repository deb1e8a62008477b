"""What a URDF without a sidecar gets: a camera that frames it within the sensor's range, a crop
cube around it, and a starting sidecar that names these so a user can edit them."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import yaml

from skeletons.sidecar import Camera
from skeletons.skeleton import Skeleton

SENSOR_RANGE_M = (0.35, 4.0)  # a structured-light sensor's working range (PrimeSense, Kinect v1)
FRAME_FILL = 0.4  # the home pose's extent spans this fraction of the frame's height ...
FAR_MARGIN = 0.8  # ... unless that puts it beyond this fraction of the sensor's far range


def home_extent(skel: Skeleton) -> float:
    """Diagonal (m) of the box around the home keypoints; at least 2 cm."""
    return max(float((skel.home.max(0).values - skel.home.min(0).values).norm()), 0.02)


def default_camera(skel: Skeleton) -> Camera:
    """A front-view 640 x 480 camera that frames the home extent to about 40% of the frame's height,
    brought nearer when that would be beyond the sensor's range (a 1.8 m figure at 5.7 m would give
    empty frames): then the object fills more of the frame instead."""
    cam = Camera()
    distance = cam.fy * home_extent(skel) / (FRAME_FILL * cam.height)
    distance = min(max(distance, SENSOR_RANGE_M[0] / 0.9), FAR_MARGIN * SENSOR_RANGE_M[1] / 1.1)
    return dataclasses.replace(cam, distance=(0.9 * distance, 1.1 * distance), view="front")


def default_cube_mm(skel: Skeleton) -> float:
    """The crop cube (mm): the home pose spans most of it."""
    return max(1150.0 * home_extent(skel), 30.0)


def starting_sidecar(skel: Skeleton) -> dict[str, Any]:
    """The sidecar a URDF behaves as if it had: every key a user may edit, filled with what is derived."""
    camera = skel.sidecar.camera or default_camera(skel)
    cam = {k: ([round(x, 3) for x in v] if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(camera).items()}
    crop = skel.sidecar.crop
    return {"description": f"{skel.name}: {skel.num_keypoints} keypoints (edit me)",
            "keypoints": {k: link for k, link in zip(skel.keypoints, skel.keypoint_links, strict=True)},
            "subsets": {k: [skel.keypoints[i] for i in v] for k, v in skel.subsets.items() if k != "all"},
            "camera": cam,
            "cube_mm": round(skel.sidecar.cube_mm or default_cube_mm(skel), 1),
            "crop": {"floor_band": None if crop is None or crop.floor_band is None else list(crop.floor_band),
                     "gate_mm": 0.0 if crop is None else crop.gate_mm},
            "synth": dict(skel.sidecar.synth)}


def sidecar_yaml(skel: Skeleton) -> str:
    """:func:`starting_sidecar` as YAML with a comment per key."""
    notes = {"keypoints": "keypoint name -> link, parents before children",
             "camera": "view: top (looking down on the object's +z) or front; distance: metres",
             "cube_mm": "side of the metric crop cube around the object",
             "crop": "object pixels: floor_band [lo, hi] mm above the floor (top views) or depth within gate_mm "
                     "of the nearest pixel (front views; 0 = half the cube)",
             "synth": "generator settings, e.g. {background: {kind: arena}, noise: {model: tof}}"}
    out = [f"# Sidecar of {skel.urdf_path.name}: what URDF cannot say. Edit, then: python -m skeletons check {skel.urdf_path}"]
    for key, value in starting_sidecar(skel).items():
        if key in notes:
            out.append(f"# {notes[key]}")
        if isinstance(value, dict):
            out.append(yaml.safe_dump({key: value}, sort_keys=False, default_flow_style=None, width=110).rstrip())
        else:
            out.append(f"{key}: {json.dumps(value)}")  # a JSON scalar is YAML too
    return "\n".join(out) + "\n"
