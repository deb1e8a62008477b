"""Depth cameras by name: intrinsics, resolution, sensor kind and working range.

The values are typical factory ones (each unit differs by a few pixels); a calibrated camera's
own intrinsics always win. Shared by synth (which camera renders a full frame) and infer
(``infer track --camera NAME``), so a user need not look them up.
"""

from __future__ import annotations

from dataclasses import dataclass

from synth.camera import Intrinsics


@dataclass(frozen=True)
class CameraModel:
    """A depth camera: ``sensor`` is the noise model's kind, ``range_m`` where it returns depth."""

    name: str
    intrinsics: Intrinsics
    sensor: str  # structured_light | tof | active_stereo
    range_m: tuple[float, float]
    description: str


CAMERAS: dict[str, CameraModel] = {c.name: c for c in (
    CameraModel("kinect2", Intrinsics(365.5, 365.5, 254.9, 205.4, 512, 424), "tof", (0.5, 4.5),
                "Kinect v2 (time of flight), 512x424, as rodent rigs record it"),
    CameraModel("kinect1", Intrinsics(588.03, 587.07, 320.0, 240.0, 640, 480), "structured_light", (0.4, 4.0),
                "Kinect v1, 640x480 (NYU hand data set's intrinsics)"),
    CameraModel("primesense", Intrinsics(570.3, 570.3, 320.0, 240.0, 640, 480), "structured_light", (0.35, 4.0),
                "PrimeSense Carmine 1.09, 640x480 (the paper's mouse camera)"),
    CameraModel("realsense-d435-848x480", Intrinsics(426.0, 426.0, 424.0, 240.0, 848, 480), "active_stereo", (0.2, 6.0),
                "Intel RealSense D435/D415 depth at 848x480 (the recommended mode)"),
    CameraModel("realsense-d435-1280x720", Intrinsics(639.0, 639.0, 640.0, 360.0, 1280, 720), "active_stereo", (0.3, 6.0),
                "Intel RealSense D435 depth at 1280x720"),
    CameraModel("realsense-d435-640x480", Intrinsics(383.0, 383.0, 320.0, 240.0, 640, 480), "active_stereo", (0.2, 6.0),
                "Intel RealSense D435 depth at 640x480"),
)}
CAMERAS["realsense-d435"] = CAMERAS["realsense-d435-848x480"]


def camera(name: str) -> CameraModel:
    """The camera called ``name``; a clear error listing the known names otherwise."""
    if name not in CAMERAS:
        raise ValueError(f"camera {name!r}: unknown; expected one of {', '.join(sorted(CAMERAS))}")
    return CAMERAS[name]


def choose_intrinsics(shape: tuple[int, int], source: str, camera_name: str | None = None, intrinsics: str | None = None,
                      own: Intrinsics | None = None, own_name: str = "its own") -> Intrinsics:
    """The intrinsics of frames (H, W) from ``source``: ``intrinsics`` "fx,fy,cx,cy" over a camera
    by name over ``own`` (the file's, or a skeleton's camera); an error naming the way out when none
    fits the frames' size (a camera's intrinsics at another resolution would put every point wrong)."""
    h, w = shape
    if intrinsics:
        try:
            fx, fy, cx, cy = (float(v) for v in intrinsics.split(","))
        except ValueError:
            raise ValueError(f"--intrinsics {intrinsics!r}: expected four numbers fx,fy,cx,cy in pixels") from None
        k = Intrinsics(fx, fy, cx, cy, w, h)
    elif camera_name:
        k = camera(camera_name).intrinsics
        if (k.width, k.height) != (w, h):
            raise ValueError(f"--camera {camera_name} is {k.width}x{k.height} but {source} has {w}x{h} frames; "
                             "pick the preset of that resolution or pass --intrinsics fx,fy,cx,cy")
    elif own is not None and (own.width, own.height) == (w, h):
        k = own
    else:
        why = "no intrinsics" if own is None else f"{w}x{h} frames, but {own_name} camera is {own.width}x{own.height}"
        raise ValueError(f"{source}: {why}; pass --camera NAME ({', '.join(sorted(CAMERAS))}) or --intrinsics fx,fy,cx,cy")
    k.check(f"intrinsics for {source}")
    return k
