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
_renderers: dict[tuple[int, int], pyrender.OffscreenRenderer] = {}


def renderer(width: int, height: int) -> pyrender.OffscreenRenderer:
    """The process's renderer for this viewport size, created once and reused."""
    key = (int(width), int(height))
    if key not in _renderers:
        _renderers[key] = pyrender.OffscreenRenderer(*key)
        if len(_renderers) == 1:
            from OpenGL import GL

            name = GL.glGetString(GL.GL_RENDERER)
            log.info("OpenGL renderer: %s", name.decode() if isinstance(name, bytes) else name)
    return _renderers[key]


def gl_renderer_name() -> str:
    """The GL renderer string of this process's context (creates a small one if needed)."""
    renderer(8, 8)
    from OpenGL import GL

    name = GL.glGetString(GL.GL_RENDERER)
    return name.decode() if isinstance(name, bytes) else str(name)
