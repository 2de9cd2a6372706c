"""The one offscreen OpenGL context of the process (OSMesa, core profile 3.3) and the GL
objects renderers keep in it: programs, per-mesh buffers, framebuffers, a shadow map.

Nothing happens at import time. :func:`get_context` creates the context on first use
(setting ``PYOPENGL_PLATFORM=osmesa`` before PyOpenGL is first imported) and returns the
same :class:`GLContext` ever after. OSMesa renders on the CPU (Mesa's llvmpipe), which is
deterministic: the same draw calls give the same bytes in every process.

Rendering goes to framebuffer objects; the context's own (default) framebuffer is a 1 × 1
placeholder that OSMesa needs in order to make the context current.

Call :meth:`GLContext.make_current` before drawing (another library in the process, e.g.
pyrender, may have made its own context current in between), and hold
:attr:`GLContext.lock` while drawing when several threads share the context.

Every helper below takes the ``OpenGL.GL`` module (``GLContext.gl``) and expects the
context to be current.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import threading
import weakref
from collections.abc import Iterable
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from render.geometry import MeshPart

#: Debian/Ubuntu package that provides ``libOSMesa.so``.
OSMESA_DEBIAN_PACKAGE = "libosmesa6"

#: OpenGL version requested from OSMesa (core profile).
GL_VERSION_REQUESTED = (3, 3)

_INSTALL_HINT = (
    f"install the Debian/Ubuntu package {OSMESA_DEBIAN_PACKAGE}: "
    f"`sudo apt-get install {OSMESA_DEBIAN_PACKAGE}` (or `make system-deps`)"
)

_LOCK = threading.Lock()
_CONTEXT: GLContext | None = None


class OSMesaUnavailableError(RuntimeError):
    """OSMesa (offscreen Mesa) could not be loaded or could not create a context."""


@dataclass(eq=False)
class GLContext:
    """An OSMesa OpenGL core-profile context.

    Attributes
    ----------
    handle:
        The ``OSMesaContext`` pointer.
    gl:
        The ``OpenGL.GL`` module (imported with the OSMesa platform).
    version, renderer:
        ``GL_VERSION`` and ``GL_RENDERER`` strings, e.g. ``"4.5 (Core Profile) Mesa 22.3.6"``
        and ``"llvmpipe (LLVM 15.0.6, 256 bits)"``.
    lock:
        A re-entrant lock to hold while drawing and reading back (one frame at a time).
    """

    handle: Any
    gl: ModuleType
    version: str
    renderer: str
    lock: threading.RLock
    _osmesa: ModuleType
    _buffer: Any

    def make_current(self) -> None:
        """Make this context current on the calling thread (cheap; call before drawing)."""
        ok = self._osmesa.OSMesaMakeCurrent(
            self.handle, self._buffer, self.gl.GL_UNSIGNED_BYTE, 1, 1
        )
        if not ok:
            raise OSMesaUnavailableError("OSMesaMakeCurrent failed for the render context")


def _load_osmesa() -> ctypes.CDLL:
    """Load ``libOSMesa`` (raises OSError when it is not installed).

    Kept as a separate function so that tests can simulate a machine without OSMesa.
    """
    name = ctypes.util.find_library("OSMesa")
    candidates = [name] if name else []
    candidates += ["libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"]
    errors = []
    for candidate in candidates:
        try:
            return ctypes.CDLL(candidate, mode=ctypes.RTLD_GLOBAL)
        except OSError as err:
            errors.append(str(err))
    raise OSError("; ".join(errors) or "libOSMesa not found")


def _import_pyopengl() -> tuple[ModuleType, ModuleType]:
    """Import ``OpenGL.GL`` and ``OpenGL.osmesa`` on the OSMesa platform."""
    platform = os.environ.get("PYOPENGL_PLATFORM")
    if platform is None:
        os.environ["PYOPENGL_PLATFORM"] = "osmesa"
    elif platform != "osmesa":
        raise OSMesaUnavailableError(
            f"PYOPENGL_PLATFORM must be 'osmesa' for the offscreen rasterizer, got "
            f"{platform!r}; unset it or set PYOPENGL_PLATFORM=osmesa before starting Python"
        )
    if "OpenGL.platform" in sys.modules:
        loaded = type(sys.modules["OpenGL.platform"].PLATFORM).__name__
        if loaded != "OSMesaPlatform":
            raise OSMesaUnavailableError(
                f"PyOpenGL was already imported with the {loaded} platform; the rasterizer "
                "needs PYOPENGL_PLATFORM=osmesa set before OpenGL is first imported"
            )
    from OpenGL import GL, osmesa

    return GL, osmesa


def _create_context() -> GLContext:
    try:
        _load_osmesa()
    except OSError as err:
        raise OSMesaUnavailableError(
            f"cannot load OSMesa (libOSMesa.so), which the rasterizer uses for offscreen "
            f"OpenGL: {err}. To fix, {_INSTALL_HINT}"
        ) from err
    try:
        GL, osmesa = _import_pyopengl()
    except ImportError as err:
        raise OSMesaUnavailableError(
            f"PyOpenGL could not load its OSMesa platform: {err}. To fix, {_INSTALL_HINT} "
            "and `pip install PyOpenGL`"
        ) from err
    major, minor = GL_VERSION_REQUESTED
    attribs = [
        osmesa.OSMESA_FORMAT, GL.GL_RGBA,
        osmesa.OSMESA_DEPTH_BITS, 24,
        osmesa.OSMESA_STENCIL_BITS, 0,
        osmesa.OSMESA_ACCUM_BITS, 0,
        osmesa.OSMESA_PROFILE, osmesa.OSMESA_CORE_PROFILE,
        osmesa.OSMESA_CONTEXT_MAJOR_VERSION, major,
        osmesa.OSMESA_CONTEXT_MINOR_VERSION, minor,
        0,
    ]  # fmt: skip
    handle = osmesa.OSMesaCreateContextAttribs((ctypes.c_int * len(attribs))(*attribs), None)
    if not handle:
        raise OSMesaUnavailableError(
            f"OSMesaCreateContextAttribs returned no context for OpenGL {major}.{minor} core; "
            f"Mesa >= 12 ({OSMESA_DEBIAN_PACKAGE}) is needed"
        )
    buffer = (ctypes.c_ubyte * 4)()
    if not osmesa.OSMesaMakeCurrent(handle, buffer, GL.GL_UNSIGNED_BYTE, 1, 1):
        osmesa.OSMesaDestroyContext(handle)
        raise OSMesaUnavailableError("OSMesaMakeCurrent failed for a new OpenGL core context")
    version = GL.glGetString(GL.GL_VERSION).decode("ascii", "replace")
    renderer = GL.glGetString(GL.GL_RENDERER).decode("ascii", "replace")
    return GLContext(
        handle=handle,
        gl=GL,
        version=version,
        renderer=renderer,
        lock=threading.RLock(),
        _osmesa=osmesa,
        _buffer=buffer,
    )


def get_context() -> GLContext:
    """The process's OSMesa context, created on first call and current on return.

    Raises :class:`OSMesaUnavailableError` (naming the package ``libosmesa6`` and how to
    install it) when OSMesa cannot be loaded.
    """
    global _CONTEXT
    with _LOCK:
        if _CONTEXT is None:
            _CONTEXT = _create_context()
        context = _CONTEXT
    context.make_current()
    return context


# --- GL objects ------------------------------------------------------------------------------


class Program:
    """A linked GLSL program with cached uniform locations (a uniform the compiler dropped
    has location −1, which GL ignores)."""

    def __init__(self, gl: Any, name: str, vertex: str, fragment: str) -> None:
        self.gl = gl
        self.name = name
        self.id = int(gl.glCreateProgram())
        shader_ids = []
        for kind, source in ((gl.GL_VERTEX_SHADER, vertex), (gl.GL_FRAGMENT_SHADER, fragment)):
            sid = gl.glCreateShader(kind)
            gl.glShaderSource(sid, source)
            gl.glCompileShader(sid)
            if not gl.glGetShaderiv(sid, gl.GL_COMPILE_STATUS):
                log = gl.glGetShaderInfoLog(sid).decode("utf-8", "replace")
                raise RuntimeError(f"GLSL compile error in the {name!r} program: {log}")
            gl.glAttachShader(self.id, sid)
            shader_ids.append(sid)
        gl.glLinkProgram(self.id)
        if not gl.glGetProgramiv(self.id, gl.GL_LINK_STATUS):
            log = gl.glGetProgramInfoLog(self.id).decode("utf-8", "replace")
            raise RuntimeError(f"GLSL link error in the {name!r} program: {log}")
        for sid in shader_ids:
            gl.glDetachShader(self.id, sid)
            gl.glDeleteShader(sid)
        self._locations: dict[str, int] = {}

    def loc(self, name: str) -> int:
        location = self._locations.get(name)
        if location is None:
            location = int(self.gl.glGetUniformLocation(self.id, name))
            self._locations[name] = location
        return location

    def use(self) -> None:
        self.gl.glUseProgram(self.id)

    def mat4(self, name: str, m: np.ndarray) -> None:
        self.gl.glUniformMatrix4fv(self.loc(name), 1, True, np.asarray(m, dtype=np.float32))

    def mat3(self, name: str, m: np.ndarray) -> None:
        self.gl.glUniformMatrix3fv(self.loc(name), 1, True, np.asarray(m, dtype=np.float32))

    def vec3(self, name: str, v: Iterable[Any] | np.ndarray) -> None:
        a = np.asarray(v, dtype=np.float32).reshape(-1, 3)
        self.gl.glUniform3fv(self.loc(name), len(a), a)

    def vec2(self, name: str, v: Iterable[Any] | np.ndarray) -> None:
        a = np.asarray(v, dtype=np.float32).reshape(-1, 2)
        self.gl.glUniform2fv(self.loc(name), len(a), a)

    def f1(self, name: str, x: float) -> None:
        self.gl.glUniform1f(self.loc(name), float(x))

    def i1(self, name: str, x: int) -> None:
        self.gl.glUniform1i(self.loc(name), int(x))

    def u1(self, name: str, x: int) -> None:
        self.gl.glUniform1ui(self.loc(name), int(x))

    def delete(self) -> None:
        self.gl.glDeleteProgram(self.id)


@dataclass(eq=False)
class PartBuffers:
    """The GPU copy of one MeshPart: a vertex array with position (location 0) and normal
    (location 1) buffers and a uint32 index buffer; ``bounds`` (2, 3) float64 world m."""

    part_ref: weakref.ReferenceType[MeshPart]
    vao: int
    vbo_position: int
    vbo_normal: int
    ibo: int
    version: int
    n_vertices: int
    faces_id: int
    n_indices: int
    bounds: np.ndarray

    def draw(self, gl: Any) -> None:
        """Draw its triangles with the current program."""
        if self.n_indices:
            gl.glBindVertexArray(self.vao)
            gl.glDrawElements(gl.GL_TRIANGLES, self.n_indices, gl.GL_UNSIGNED_INT, None)


class MeshBufferCache:
    """GPU buffers per :class:`~render.geometry.MeshPart`, keyed by identity and
    ``version``: :meth:`sync` uploads new parts, re-uploads parts whose version (or
    arrays) changed and frees the buffers of parts no longer present."""

    def __init__(self) -> None:
        self._entries: dict[int, PartBuffers] = {}

    def __getitem__(self, part: MeshPart) -> PartBuffers:
        return self._entries[id(part)]

    def __len__(self) -> int:
        return len(self._entries)

    def counts(self) -> dict[str, int]:
        """Live GL objects: buffers (3 per part) and vertex arrays (1 per part)."""
        return {"buffers": 3 * len(self._entries), "vertex_arrays": len(self._entries)}

    def sync(self, gl: Any, parts: Iterable[MeshPart]) -> tuple[int, int]:
        """Make the GPU hold exactly ``parts``; returns (parts uploaded, parts freed)."""
        present = set()
        uploads = 0
        for part in parts:
            key = id(part)
            present.add(key)
            entry = self._entries.get(key)
            if entry is not None and entry.part_ref() is not part:
                self._free(gl, key)  # a dead part's id reused by a new object
                entry = None
            if entry is None:
                self._entries[key] = self._upload(gl, part)
                uploads += 1
            elif (
                entry.version != part.version
                or entry.n_vertices != len(part.vertices)
                or entry.faces_id != id(part.faces)
            ):
                self._update(gl, entry, part)
                uploads += 1
        stale = [key for key in self._entries if key not in present]
        for key in stale:
            self._free(gl, key)
        return uploads, len(stale)

    def clear(self, gl: Any) -> None:
        for key in list(self._entries):
            self._free(gl, key)

    @staticmethod
    def _buffer_data(gl: Any, target: int, array: np.ndarray, usage: int) -> None:
        # GL wants a non-empty store; an empty part gets a 12-byte placeholder.
        gl.glBufferData(target, max(array.nbytes, 12), array if array.size else None, usage)

    def _upload(self, gl: Any, part: MeshPart) -> PartBuffers:
        vao = int(gl.glGenVertexArrays(1))
        vbo_position, vbo_normal, ibo = (int(b) for b in gl.glGenBuffers(3))
        gl.glBindVertexArray(vao)
        for location, vbo, data in (
            (0, vbo_position, part.vertices),
            (1, vbo_normal, part.normals),
        ):
            gl.glBindBuffer(gl.GL_ARRAY_BUFFER, vbo)
            self._buffer_data(gl, gl.GL_ARRAY_BUFFER, data, gl.GL_DYNAMIC_DRAW)
            gl.glVertexAttribPointer(location, 3, gl.GL_FLOAT, gl.GL_FALSE, 0, None)
            gl.glEnableVertexAttribArray(location)
        gl.glBindBuffer(gl.GL_ELEMENT_ARRAY_BUFFER, ibo)
        self._buffer_data(gl, gl.GL_ELEMENT_ARRAY_BUFFER, part.faces, gl.GL_STATIC_DRAW)
        gl.glBindVertexArray(0)
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, 0)
        return PartBuffers(
            part_ref=weakref.ref(part),
            vao=vao,
            vbo_position=vbo_position,
            vbo_normal=vbo_normal,
            ibo=ibo,
            version=part.version,
            n_vertices=len(part.vertices),
            faces_id=id(part.faces),
            n_indices=int(part.faces.size),
            bounds=_part_bounds(part),
        )

    def _update(self, gl: Any, entry: PartBuffers, part: MeshPart) -> None:
        same_size = entry.n_vertices == len(part.vertices)
        for vbo, data in ((entry.vbo_position, part.vertices), (entry.vbo_normal, part.normals)):
            gl.glBindBuffer(gl.GL_ARRAY_BUFFER, vbo)
            if same_size and data.nbytes:
                gl.glBufferSubData(gl.GL_ARRAY_BUFFER, 0, data.nbytes, data)
            else:
                self._buffer_data(gl, gl.GL_ARRAY_BUFFER, data, gl.GL_DYNAMIC_DRAW)
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, 0)
        if entry.faces_id != id(part.faces) or entry.n_indices != part.faces.size:
            gl.glBindVertexArray(entry.vao)
            gl.glBindBuffer(gl.GL_ELEMENT_ARRAY_BUFFER, entry.ibo)
            self._buffer_data(gl, gl.GL_ELEMENT_ARRAY_BUFFER, part.faces, gl.GL_STATIC_DRAW)
            gl.glBindVertexArray(0)
        entry.version = part.version
        entry.n_vertices = len(part.vertices)
        entry.faces_id = id(part.faces)
        entry.n_indices = int(part.faces.size)
        entry.bounds = _part_bounds(part)

    def _free(self, gl: Any, key: int) -> None:
        entry = self._entries.pop(key)
        gl.glDeleteVertexArrays(1, [entry.vao])
        gl.glDeleteBuffers(3, [entry.vbo_position, entry.vbo_normal, entry.ibo])


def _part_bounds(part: MeshPart) -> np.ndarray:
    if len(part.faces) == 0 or len(part.vertices) == 0:
        return np.zeros((2, 3))
    return part.bounds()


#: Colour attachments of a :class:`RenderTarget` (index = fragment output location).
TARGET_FORMATS = ("GL_RGB32F", "GL_R32F", "GL_R8UI")


@dataclass(eq=False)
class RenderTarget:
    """A framebuffer of one size: colour 0 ``GL_RGB32F``, colour 1 ``GL_R32F``, colour 2
    ``GL_R8UI`` and a ``GL_DEPTH_COMPONENT24`` depth buffer (renderbuffers), with
    preallocated readback arrays ``rgb`` (H, W, 3) float32, ``depth`` (H, W) float32 and
    ``labels`` (H, W) uint8."""

    width: int
    height: int
    fbo: int
    renderbuffers: list[int]
    rgb: np.ndarray = field(repr=False)
    depth: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)

    @classmethod
    def create(cls, gl: Any, width: int, height: int) -> RenderTarget:
        fbo = int(gl.glGenFramebuffers(1))
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fbo)
        renderbuffers = []
        formats = [getattr(gl, name) for name in TARGET_FORMATS] + [gl.GL_DEPTH_COMPONENT24]
        attachments = [gl.GL_COLOR_ATTACHMENT0 + i for i in range(3)] + [gl.GL_DEPTH_ATTACHMENT]
        for attachment, fmt in zip(attachments, formats, strict=True):
            rb = int(gl.glGenRenderbuffers(1))
            gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, rb)
            gl.glRenderbufferStorage(gl.GL_RENDERBUFFER, fmt, width, height)
            gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, attachment, gl.GL_RENDERBUFFER, rb)
            renderbuffers.append(rb)
        status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        target = cls(
            width,
            height,
            fbo,
            renderbuffers,
            rgb=np.empty((height, width, 3), dtype=np.float32),
            depth=np.empty((height, width), dtype=np.float32),
            labels=np.empty((height, width), dtype=np.uint8),
        )
        if status != gl.GL_FRAMEBUFFER_COMPLETE:
            target.delete(gl)
            raise RuntimeError(
                f"framebuffer {width}x{height} with {', '.join(TARGET_FORMATS)} is incomplete "
                f"(status 0x{int(status):x})"
            )
        return target

    def read(self, gl: Any, name: str, window: tuple[slice, slice] | None = None) -> np.ndarray:
        """Read attachment ``"rgb"``, ``"depth"`` or ``"labels"`` into its preallocated
        array (row 0 = window y 0) and return that array. ``window``: (rows, columns)
        slices with explicit bounds, read only those pixels into their place in the array
        (the rest keeps what it held)."""
        from OpenGL.raw.GL.VERSION.GL_1_0 import glReadPixels

        index, fmt, kind, array = {
            "rgb": (0, gl.GL_RGB, gl.GL_FLOAT, self.rgb),
            "depth": (1, gl.GL_RED, gl.GL_FLOAT, self.depth),
            "labels": (2, gl.GL_RED_INTEGER, gl.GL_UNSIGNED_BYTE, self.labels),
        }[name]
        rows, cols = (slice(0, self.height), slice(0, self.width)) if window is None else window
        r0, r1, c0, c1 = rows.start, rows.stop, cols.start, cols.stop
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self.fbo)
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)
        gl.glPixelStorei(gl.GL_PACK_ROW_LENGTH, self.width)
        gl.glReadBuffer(gl.GL_COLOR_ATTACHMENT0 + index)
        first = array[r0:r1, c0:c1]  # a view: its data pointer is the window's first pixel
        glReadPixels(c0, r0, c1 - c0, r1 - r0, fmt, kind, first.ctypes.data_as(ctypes.c_void_p))
        gl.glPixelStorei(gl.GL_PACK_ROW_LENGTH, 0)
        return array

    def delete(self, gl: Any) -> None:
        gl.glDeleteFramebuffers(1, [self.fbo])
        gl.glDeleteRenderbuffers(len(self.renderbuffers), self.renderbuffers)


@dataclass(eq=False)
class ShadowMap:
    """A square ``GL_DEPTH_COMPONENT32F`` texture with hardware depth comparison
    (``sampler2DShadow``, bilinear PCF) and its depth-only framebuffer. Outside the map
    (border) every lookup reads lit."""

    size: int
    texture: int
    fbo: int

    @classmethod
    def create(cls, gl: Any, size: int) -> ShadowMap:
        tex = int(gl.glGenTextures(1))
        gl.glBindTexture(gl.GL_TEXTURE_2D, tex)
        gl.glTexImage2D(
            gl.GL_TEXTURE_2D, 0, gl.GL_DEPTH_COMPONENT32F, size, size, 0,
            gl.GL_DEPTH_COMPONENT, gl.GL_FLOAT, None,
        )  # fmt: skip
        for key, value in (
            (gl.GL_TEXTURE_MIN_FILTER, gl.GL_LINEAR),
            (gl.GL_TEXTURE_MAG_FILTER, gl.GL_LINEAR),
            (gl.GL_TEXTURE_WRAP_S, gl.GL_CLAMP_TO_BORDER),
            (gl.GL_TEXTURE_WRAP_T, gl.GL_CLAMP_TO_BORDER),
            (gl.GL_TEXTURE_COMPARE_MODE, gl.GL_COMPARE_REF_TO_TEXTURE),
            (gl.GL_TEXTURE_COMPARE_FUNC, gl.GL_LEQUAL),
        ):
            gl.glTexParameteri(gl.GL_TEXTURE_2D, key, value)
        gl.glTexParameterfv(
            gl.GL_TEXTURE_2D, gl.GL_TEXTURE_BORDER_COLOR, np.ones(4, dtype=np.float32)
        )
        fbo = int(gl.glGenFramebuffers(1))
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fbo)
        gl.glFramebufferTexture2D(
            gl.GL_FRAMEBUFFER, gl.GL_DEPTH_ATTACHMENT, gl.GL_TEXTURE_2D, tex, 0
        )
        gl.glDrawBuffer(gl.GL_NONE)
        gl.glReadBuffer(gl.GL_NONE)
        status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, 0)
        shadow_map = cls(size, tex, fbo)
        if status != gl.GL_FRAMEBUFFER_COMPLETE:
            shadow_map.delete(gl)
            raise RuntimeError(f"shadow framebuffer {size}² incomplete (status 0x{int(status):x})")
        return shadow_map

    def delete(self, gl: Any) -> None:
        gl.glDeleteFramebuffers(1, [self.fbo])
        gl.glDeleteTextures([self.texture])
