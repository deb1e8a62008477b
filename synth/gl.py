"""The one place that chooses the OpenGL platform and imports pyrender.

EGL works headless with Mesa's llvmpipe and with NVIDIA drivers. It must be set before anything
imports OpenGL, and EGL contexts do not survive fork: workers start with spawn and import this.
"""

from __future__ import annotations

import logging
import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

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
