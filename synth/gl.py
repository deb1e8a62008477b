"""The one place that chooses the OpenGL platform and imports pyrender.

EGL works headless with Mesa's llvmpipe and with NVIDIA drivers. It must be set before anything
imports OpenGL, and EGL contexts do not survive fork: workers start with spawn and import this.
"""

from __future__ import annotations

import logging
import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pyrender  # noqa: E402

log = logging.getLogger(__name__)
_state: dict[str, object] = {}


def renderer(width: int, height: int) -> pyrender.OffscreenRenderer:
    """The process's one renderer (one GL context), resized to this viewport."""
    r = _state.get("renderer")
    if r is None:
        r = _state["renderer"] = pyrender.OffscreenRenderer(int(width), int(height))
        log.info("OpenGL renderer: %s", gl_renderer_name())
    if (r.viewport_width, r.viewport_height) != (int(width), int(height)):
        r.viewport_width, r.viewport_height = int(width), int(height)
    return r


def gl_renderer_name() -> str:
    """The GL renderer string of this process's context."""
    renderer(8, 8)
    from OpenGL import GL

    name = GL.glGetString(GL.GL_RENDERER)
    return name.decode() if isinstance(name, bytes) else str(name)


def _last_covered(edge: float, axis: int) -> int:
    """Render a quad whose far edge along ``axis`` (0: x, 1: y) lies ``edge`` px past pixel 20's
    centre (OpenCV pixel coordinates) in a 32 x 32 view; return the last covered pixel."""
    f, z, c = 100.0, 1.0, 16.0
    far = (20 + edge - (c - 0.5)) / f * z
    lo = -0.1
    x1, y1 = (far, 0.1) if axis == 0 else (0.1, far)
    quad = np.array([[lo, -lo, -z], [x1, -lo, -z], [x1, -y1, -z], [lo, -y1, -z]], np.float32)  # GL: y up
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]], np.uint32)
    scene = pyrender.Scene()
    scene.add(pyrender.Mesh([pyrender.Primitive(positions=quad, indices=faces, mode=pyrender.GLTF.TRIANGLES)]))
    scene.add(pyrender.IntrinsicsCamera(f, f, c, c, znear=0.1, zfar=3.0))
    depth = renderer(32, 32).render(scene, flags=pyrender.RenderFlags.DEPTH_ONLY)
    return int(np.nonzero(depth.any(axis=axis))[0].max())


def pixel_offset() -> tuple[float, float]:
    """Where this driver's rasteriser starts covering a pixel, relative to its centre, per axis.

    Ideal: 0 (a pixel is covered when its centre is). Mesa's llvmpipe measures about (-0.12, +0.38)
    through pyrender; adding these to the principal point makes rendered images agree with
    :func:`synth.camera.project` to a few hundredths of a pixel. Measured once per process.
    """
    if "offset" not in _state:
        found = []
        for axis in (0, 1):
            lo, hi = -0.75, 0.75  # last covered is 19 at lo, 20 at hi
            for _ in range(12):
                mid = (lo + hi) / 2
                lo, hi = (lo, mid) if _last_covered(mid, axis) >= 20 else (mid, hi)
            found.append(round((lo + hi) / 2, 3))
        _state["offset"] = (found[0], found[1])
        log.debug("rasteriser pixel offset: %s", _state["offset"])
    return _state["offset"]  # type: ignore[return-value]
