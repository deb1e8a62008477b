"""Depth and object mask of many views in one pass, on the process's EGL context.

pyrender opens the context (synth/gl.py: one per process, EGL, created after spawn); this module
draws with a program of its own. Positions come in the OpenCV camera frame with a fourth component
(1 on the object, 0 elsewhere); the fragment shader writes the camera-frame z into a float target,
negated on the object, so depth is exact (no depth-buffer linearisation) and the object mask comes
free. Views are tiled into one atlas: one upload, one draw per view, one read-back per batch. A pixel
is covered when its centre is (no multisampling), so OpenCV's convention holds without offsets.
"""

from __future__ import annotations

import ctypes

import numpy as np

from synth.camera import Intrinsics

_VERTEX = """#version 330 core
layout(location = 0) in vec4 pos;
uniform mat4 P;
out float zcam;
out float obj;
void main() { gl_Position = P * vec4(pos.xyz, 1.0); zcam = pos.z; obj = pos.w; }
"""
_FRAGMENT = """#version 330 core
in float zcam;
in float obj;
layout(location = 0) out float result;
void main() { result = obj > 0.5 ? -zcam : zcam; }
"""
ATLAS = 2048  # widest atlas row, pixels; taller batches are split


def projection(k: Intrinsics, near: float, far: float) -> np.ndarray:
    """(4, 4) float32 clip <- OpenCV camera for an image of k.width x k.height whose row v is window
    row v (read back top row first), pixel u's centre at window x = u + 0.5."""
    w, h = k.width, k.height
    return np.array([[2 * k.fx / w, 0, 2 * (k.cx + 0.5) / w - 1, 0],
                     [0, 2 * k.fy / h, 2 * (k.cy + 0.5) / h - 1, 0],
                     [0, 0, (far + near) / (far - near), -2 * far * near / (far - near)],
                     [0, 0, 1, 0]], np.float32)


def pack(sizes: list[tuple[int, int]], width: int = ATLAS) -> tuple[list[tuple[int, int]], int, int]:
    """Shelf packing: the (x, y) of each (w, h) tile in rows of at most ``width``; atlas (W, H)."""
    width = max([width, *(w for w, _ in sizes)])
    x = y = row = used = 0
    where = []
    for w, h in sizes:
        if x + w > width:
            x, y, row = 0, y + row, 0
        where.append((x, y))
        x, row, used = x + w, max(row, h), max(used, x + w)
    return where, used, y + row


class Rasteriser:
    """GL objects of the depth-and-mask program, created on first use in this process."""

    def __init__(self) -> None:
        self._gl = None
        self._size = (0, 0)

    def _setup(self) -> None:
        from synth.gl import renderer  # imports pyrender: only where something is rendered

        renderer(8, 8)  # the process's context, current from here on
        from OpenGL import GL

        prog = GL.glCreateProgram()
        for src, kind in ((_VERTEX, GL.GL_VERTEX_SHADER), (_FRAGMENT, GL.GL_FRAGMENT_SHADER)):
            sh = GL.glCreateShader(kind)
            GL.glShaderSource(sh, src)
            GL.glCompileShader(sh)
            if not GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS):
                raise RuntimeError(f"depth shader: {GL.glGetShaderInfoLog(sh)}")
            GL.glAttachShader(prog, sh)
        GL.glLinkProgram(prog)
        self._gl = GL
        self.prog, self.loc = prog, GL.glGetUniformLocation(prog, "P")
        self.vao = GL.glGenVertexArrays(1)
        self.vbo, self.ebo = GL.glGenBuffers(2)
        self.fbo = GL.glGenFramebuffers(1)
        self.colour, self.depth = GL.glGenRenderbuffers(2)

    def _target(self, w: int, h: int) -> None:
        """Grow the colour (R32F) and depth targets to at least w x h."""
        GL = self._gl
        if w <= self._size[0] and h <= self._size[1]:
            return
        w, h = max(w, self._size[0]), max(h, self._size[1])
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self.colour)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_R32F, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self.depth)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, w, h)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self.colour)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self.depth)
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"depth target {w}x{h}: framebuffer incomplete on this OpenGL driver")
        self._size = (w, h)

    def render(self, geometries: list[tuple[np.ndarray, np.ndarray]],
               views: list[tuple[int, np.ndarray, int, int]], cull: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per view ``(geometry index, projection (4, 4), width, height)``: depth (H, W) float32
        (0: nothing) and object mask (H, W) bool. ``geometries``: (positions (N, 4), faces (F, 3)).
        ``cull``: skip back faces (counter-clockwise seen from outside is front; the projection keeps
        image rows top-down, which mirrors the window, so front faces arrive clockwise), about half
        the rasterising for closed, outward-wound meshes."""
        if self._gl is None:
            self._setup()
        where, aw, ah = pack([(w, h) for _, _, w, h in views])
        if ah > ATLAS and len(views) > 1:  # too tall for one target: halve the batch
            half = len(views) // 2
            return self.render(geometries, views[:half], cull) + self.render(geometries, views[half:], cull)
        GL = self._gl
        offsets = np.cumsum([0] + [len(p) for p, _ in geometries])
        pos = np.concatenate([p for p, _ in geometries]).astype(np.float32) if geometries else np.zeros((0, 4), np.float32)
        faces = [f + np.uint32(o) for (_, f), o in zip(geometries, offsets[:-1], strict=True)]
        starts = np.cumsum([0] + [f.size for f in faces])
        idx = np.concatenate(faces).astype(np.uint32).ravel() if faces else np.zeros(0, np.uint32)
        self._target(aw, ah)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        GL.glUseProgram(self.prog)
        GL.glBindVertexArray(self.vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self.vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, max(pos.nbytes, 16), pos if len(pos) else None, GL.GL_STREAM_DRAW)
        GL.glEnableVertexAttribArray(0)
        GL.glVertexAttribPointer(0, 4, GL.GL_FLOAT, False, 16, None)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, self.ebo)
        GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, max(idx.nbytes, 4), idx if len(idx) else None, GL.GL_STREAM_DRAW)
        if cull:
            GL.glEnable(GL.GL_CULL_FACE)
            GL.glCullFace(GL.GL_BACK)
            GL.glFrontFace(GL.GL_CW)
        else:
            GL.glDisable(GL.GL_CULL_FACE)
        GL.glDisable(GL.GL_BLEND)
        GL.glDisable(GL.GL_MULTISAMPLE)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glDepthFunc(GL.GL_LESS)
        GL.glDisable(GL.GL_SCISSOR_TEST)
        GL.glViewport(0, 0, aw, ah)
        GL.glClearColor(0.0, 0.0, 0.0, 0.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_SCISSOR_TEST)
        for (g, proj, w, h), (x, y) in zip(views, where, strict=True):
            count = int(starts[g + 1] - starts[g])
            if count == 0:
                continue
            GL.glViewport(x, y, w, h)
            GL.glScissor(x, y, w, h)
            GL.glUniformMatrix4fv(self.loc, 1, True, proj)
            GL.glDrawElements(GL.GL_TRIANGLES, count, GL.GL_UNSIGNED_INT, ctypes.c_void_p(int(starts[g]) * 4))
        GL.glDisable(GL.GL_SCISSOR_TEST)
        GL.glDisable(GL.GL_CULL_FACE)
        GL.glFrontFace(GL.GL_CCW)
        out = np.empty((ah, aw), np.float32)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 4)
        from OpenGL.raw.GL.VERSION.GL_1_0 import glReadPixels

        glReadPixels(0, 0, aw, ah, GL.GL_RED, GL.GL_FLOAT, out.ctypes.data_as(ctypes.c_void_p))
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        tiles = [out[y:y + h, x:x + w] for (_, _, w, h), (x, y) in zip(views, where, strict=True)]
        return [(np.abs(t), t < 0) for t in tiles]
