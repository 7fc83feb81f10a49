"""Headless OpenGL: the one place where the platform (EGL or OSMesa) is chosen.

``auto`` tries EGL first (Mesa llvmpipe on a CPU machine, the vendor driver on a
GPU machine) and falls back to OSMesa.  glcontext has no OSMesa backend, so that
path creates a core-profile context with ``OSMesaCreateContextAttribs`` through
ctypes and hands ``OSMesaGetProcAddress`` to moderngl as its function loader.
The backend can also be chosen with the ``CAUSTICS_GL`` environment variable.
:class:`GLObjects` releases what a GL stage made on its context, all together.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from contextlib import ExitStack
from dataclasses import dataclass
from typing import TypeVar

import moderngl

from caustics.core.errors import CausticsError, RunFailure
from caustics.core.interrupts import deferred

BACKENDS = ("auto", "egl", "osmesa")
ENV_VAR = "CAUSTICS_GL"
GL_REQUIRE = 330  # core profile 3.3: geometry shaders, float render targets

# OSMesa constants (GL/osmesa.h)
_OSMESA_FORMAT, _OSMESA_RGBA = 0x22, 0x1908
_OSMESA_PROFILE, _OSMESA_CORE_PROFILE = 0x33, 0x34
_OSMESA_MAJOR, _OSMESA_MINOR = 0x36, 0x37
_GL_UNSIGNED_BYTE = 0x1401

# Keeps each OSMesa context and its 1x1 colour buffer alive as long as the process.
_osmesa_keepalive: list[object] = []

_Released = TypeVar("_Released")  # anything with .release(): a GL object or a holder


class GLObjects(ExitStack):
    """GL objects (and holders of them) released together, the last made first: by
    :meth:`release`, or by the constructor that made them when it fails part-way."""

    def keep(self, obj: _Released) -> _Released:
        """``obj``, to be released with the others."""
        self.callback(obj.release)
        return obj

    def release(self) -> None:
        """Release everything kept (a second call releases nothing)."""
        self.close()


@dataclass
class GL:
    """A live moderngl context and the backend that made it."""

    ctx: moderngl.Context
    backend: str

    def function(self, name: str, restype: object, *argtypes: object) -> ctypes._CFuncPtr:
        """A GL entry point moderngl does not wrap (``glCompressedTexSubImage3D``), from
        the backend's own loader; RunFailure if the driver lacks it."""
        if self.backend == "osmesa":
            lib = ctypes.CDLL(ctypes.util.find_library("OSMesa") or "libOSMesa.so.8")
            lookup = lib.OSMesaGetProcAddress
        else:
            lib = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
            lookup = lib.eglGetProcAddress
        lookup.restype, lookup.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
        address = lookup(name.encode())
        if not address:
            raise RunFailure(f"the {self.backend} GL driver has no {name}")
        return ctypes.CFUNCTYPE(restype, *argtypes)(address)


def _resolve(backend: str | None) -> str:
    choice = (backend or os.environ.get(ENV_VAR) or "auto").lower()
    if choice not in BACKENDS:
        raise CausticsError(
            f"unknown GL backend {choice!r}: use one of {', '.join(BACKENDS)} "
            f"(--gl or ${ENV_VAR})"
        )
    return choice


def _create_egl() -> moderngl.Context:
    return moderngl.create_standalone_context(backend="egl", require=GL_REQUIRE)


class _OSMesaLoader:
    """The loader object moderngl.init_context expects."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self._lib = lib

    def load_opengl_function(self, name: str) -> int:
        return self._lib.OSMesaGetProcAddress(name.encode()) or 0

    def release(self) -> None:
        pass


def _create_osmesa() -> moderngl.Context:
    path = ctypes.util.find_library("OSMesa") or "libOSMesa.so.8"
    lib = ctypes.CDLL(path)
    lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
    lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
    lib.OSMesaMakeCurrent.restype = ctypes.c_int
    lib.OSMesaMakeCurrent.argtypes = [
        ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int,
    ]
    lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
    lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
    attrs = (ctypes.c_int * 11)(
        _OSMESA_FORMAT, _OSMESA_RGBA, _OSMESA_PROFILE, _OSMESA_CORE_PROFILE,
        _OSMESA_MAJOR, GL_REQUIRE // 100, _OSMESA_MINOR, GL_REQUIRE // 10 % 10, 0, 0, 0,
    )
    handle = lib.OSMesaCreateContextAttribs(attrs, None)
    if not handle:
        raise RuntimeError("OSMesaCreateContextAttribs returned no core-profile context")
    buffer = (ctypes.c_ubyte * 4)()  # rendering goes to framebuffers, not to this
    if not lib.OSMesaMakeCurrent(handle, buffer, _GL_UNSIGNED_BYTE, 1, 1):
        raise RuntimeError("OSMesaMakeCurrent failed")
    _osmesa_keepalive.append((lib, handle, buffer))
    moderngl.init_context(_OSMesaLoader(lib))
    ctx = moderngl.get_context()
    if ctx.version_code < GL_REQUIRE:
        raise RuntimeError(f"OSMesa gave OpenGL {ctx.version_code}, need {GL_REQUIRE}")
    return ctx


_CREATORS = {"egl": _create_egl, "osmesa": _create_osmesa}
_INSTALL_HINT = {
    "egl": "install Mesa's EGL "
           "(Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)",
    "osmesa": "install OSMesa (Debian/Ubuntu: apt-get install libosmesa6)",
}


def create_context(backend: str | None = None) -> GL:
    """Create a headless OpenGL >= 3.3 core context.

    ``backend`` is ``auto``, ``egl`` or ``osmesa``; ``None`` reads ``$CAUSTICS_GL``
    and defaults to ``auto``.  Raises CausticsError (one line: what failed and what
    to install) when no backend works.
    """
    choice = _resolve(backend)
    order = ("egl", "osmesa") if choice == "auto" else (choice,)
    failures = []
    for name in order:
        try:
            with deferred():  # a driver interrupted while it starts may crash at exit
                return GL(_CREATORS[name](), name)
        except Exception as exc:  # any driver failure: try the next backend
            first_line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            failures.append(f"{name}: {first_line}")
    hints = "; or ".join(_INSTALL_HINT[name] for name in order)
    raise RunFailure(f"no OpenGL {GL_REQUIRE // 100}.{GL_REQUIRE // 10 % 10} context "
                        f"({'; '.join(failures)}): {hints}")
