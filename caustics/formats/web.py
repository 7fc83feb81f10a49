"""The web folder (``caustics export web``): the pool scene as a WebGL 2 page.

::

    WEBDIR/.caustics-kind          "caustics-web"
    WEBDIR/index.html, pool.js     the page (caustics/exports/web_page/), see their headers
    WEBDIR/common.js                its 16-bit PNG decoder and inflate, the tiles pages' too
    WEBDIR/shaders/NAME            each pass's shaders as GLSL ES 3.00, the files of
                                   ``render pool`` resolved (caustics.gl.sources.es_source)
    WEBDIR/TEXTURE.png             a texture (or one per frame, TEXTURE.FFFF.png, or one
                                   per layer): 16-bit PNGs, linear, every row Up-filtered,
                                   value = sample / 65535 * scale + offset (the file's)
    WEBDIR/TEXTURE.i32, .f32       a raw texture: little-endian int32 RGBA or float32
    WEBDIR/atlas.CODEC.ktx2        a compressed tiles set's atlas, one file a codec (bc4,
                                   eac_r11), its levels ZLIB streams (KTX2 scheme 3)
    WEBDIR/BUFFER.f32, .u32        a raw vertex (float32) or index (uint32) buffer
    WEBDIR/manifest.json           written last: what the page draws, by name

The manifest is the pool's draw as data, every value from
:mod:`caustics.scenes.pool`'s GL-free functions: the passes in draw order, each
with its shaders, its static uniforms (name, GLSL type, values), its samplers
(uniform -> texture), the uniforms the page computes from its camera (uniform ->
:data:`VIEW_QUANTITIES`) and its geometry; per frame the uniforms that change
with it; the textures' files, formats and filtering; the preset views and the
limits the orbit keeps.  The page sets each uniform generically and refuses
(document.title "error: ...") a manifest of another kind or version, or a
uniform its programs lack or declare otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from caustics.formats import FolderKind, unorm16
from caustics.formats.bake import BakeSource
from caustics.formats.ktx2 import Texture, encode_ktx2
from caustics.formats.schema import FileName
from caustics.formats.tiles import COMMON_JS
from caustics.io.atomic import write_bytes_atomic

PAGE_NAMES = ("index.html", "pool.js", COMMON_JS)   # common.js: the tiles pages' too
SHADERS = "shaders"   # the folder of the passes' ES sources
# What the page computes per picture for a uniform that names one of these: the
# camera's world -> clip matrix and its inverse (column-major, as GL takes them),
# the eye (m), the rays' target size (pixels).
VIEW_QUANTITIES = ("view_projection", "inverse_view_projection", "eye", "viewport")
RAYS = "rays"         # the texture name of the supersampled float target a pass reads
# The block codecs a page may load, the order it prefers them: BC4 (desktop GPUs),
# then EAC R11 (every WebGL 2 device with ETC, phones); ZLIB, which browsers inflate.
WEB_CODECS = ("bc4", "eac_r11")
ZLIB_LEVEL = 9


@dataclass(frozen=True)
class WebUniform:
    """A uniform's GLSL type (``vec3``, ``float[4]``: arrays keep their length) and its
    values, flattened in GLSL's order (matrices column-major)."""

    type: str
    value: tuple[float, ...]


@dataclass(frozen=True)
class WebFile:
    """One texture file (or layer): 16-bit samples decode to sample / 65535 * scale +
    offset; raw files have scale 1 and offset 0."""

    file: FileName
    scale: float
    offset: float


@dataclass(frozen=True)
class WebTexture:
    """A texture: ``size`` (width, height) texels, ``channels`` of its files and the
    ``components`` uploaded (1: R, 3: RGB, 4: RGBA; grey broadcast to RGB, alpha 1);
    ``encoding`` png16 (half floats: R16F, RGB16F, RGBA16F), f32 (R32F / RGBA32F,
    ``channels`` floats a texel), i32 (R32I / RGBA32I) or ktx2 (a block-compressed
    2D array, :mod:`caustics.formats.ktx2` with ZLIB supercompression: one file a
    codec of ``codecs``, in the order the page prefers, of which it loads the first
    its browser decodes); ``filter`` nearest, linear or mipmap (trilinear: the
    file's ``levels`` mip levels, or where that is 1 levels the page builds);
    ``files`` one per frame of the loop (``per_frame``: the picture's frame is
    bound), or one per layer of a 2D array (``layers`` > 0), or one, or (ktx2) one
    per codec, each holding every layer."""

    size: tuple[int, int]
    channels: int
    components: Literal[1, 3, 4]
    encoding: Literal["png16", "f32", "i32", "ktx2"]
    filter: Literal["nearest", "linear", "mipmap"]
    wrap: Literal["clamp", "repeat"]
    anisotropy: float
    per_frame: bool
    layers: int
    levels: int
    codecs: tuple[str, ...]
    files: tuple[WebFile, ...]

    def check(self) -> None:
        blocks = self.encoding == "ktx2"
        if min(self.size) < 1 or self.channels not in (1, 3, 4) or not self.files \
                or (self.per_frame and self.layers) or self.levels < 1 \
                or (blocks and (not self.layers or self.per_frame or self.channels != 1
                                or len(self.codecs) != len(self.files)
                                or len(set(self.codecs)) != len(self.codecs)
                                or any(c not in WEB_CODECS for c in self.codecs))) \
                or (not blocks and (self.codecs or self.levels != 1 or (
                    self.layers and self.layers != len(self.files)))):
            raise ValueError("a texture's size, channels, frames, layers, levels or codecs "
                             "do not agree")


@dataclass(frozen=True)
class WebAttribute:
    """A vertex attribute: ``components`` float32s at ``offset`` floats in a vertex."""

    name: str
    components: int
    offset: int


@dataclass(frozen=True)
class WebDraw:
    """A pass's triangles: ``count`` vertices, read from ``vertices`` (float32,
    ``stride`` floats a vertex) if given, else made by the shader from gl_VertexID;
    ``indices`` (uint32) if given, ``count`` of them."""

    count: int
    vertices: FileName | None
    stride: int
    attributes: tuple[WebAttribute, ...]
    indices: FileName | None


@dataclass(frozen=True)
class WebPass:
    """One pass in draw order: its ES shaders, into the supersampled float target
    (``target`` "rays", with or without the depth test) or the canvas (the last);
    its uniforms: static, computed per picture (``view``: uniform -> quantity),
    textures (``samplers``: uniform -> texture name, or :data:`RAYS`); the frame's
    own are in :class:`WebFrame`."""

    name: str
    vertex: FileName
    fragment: FileName
    target: Literal["rays", "canvas"]
    depth_test: bool
    uniforms: dict[str, WebUniform]
    view: dict[str, Literal["view_projection", "inverse_view_projection", "eye",
                            "viewport"]]
    samplers: dict[str, str]
    draw: WebDraw


@dataclass(frozen=True)
class WebView:
    """A preset camera (m, world; vertical field of view in degrees)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float


@dataclass(frozen=True)
class WebOrbit:
    """What the page's orbit keeps: the eye at least ``min_eye_z`` m up (above the
    deck, as ``render pool``'s camera check asks) and within ``max_distance`` m of
    the target; clip distances ``near`` and ``far`` (m)."""

    min_eye_z: float
    max_distance: float
    near: float
    far: float


@dataclass(frozen=True)
class WebFrame:
    """A frame of the loop: its time (s) and the uniforms that change with it, by pass."""

    frame: int
    time_s: float
    uniforms: dict[str, dict[str, WebUniform]]


@dataclass(frozen=True)
class WebSource:
    """A folder the page was made from."""

    path: str
    bake_hash: str


@dataclass(frozen=True)
class WebManifest:
    """``manifest.json`` of a web folder (besides kind and version)."""

    page: tuple[FileName, ...]
    size: tuple[int, int]           # the page's default picture, CSS pixels (width, height)
    supersample: int                # rays per pixel side, averaged by the last pass
    exposure: float                 # linear multiplier before the tone curve
    loop_frames: int
    fps: float
    views: dict[str, WebView]
    orbit: WebOrbit
    frames: tuple[WebFrame, ...]
    textures: dict[str, WebTexture]
    passes: tuple[WebPass, ...]
    pool: WebSource
    tiles: WebSource
    bake: BakeSource

    def check(self) -> None:
        # The frames listed first: list(range(loop_frames)) of a hostile 2**70 would not end.
        if self.loop_frames != len(self.frames) or \
                [f.frame for f in self.frames] != list(range(self.loop_frames)):
            raise ValueError("frames are not every frame of the loop in order")
        if not self.passes or self.passes[-1].target != "canvas" or any(
                p.target != "rays" for p in self.passes[:-1]):
            raise ValueError("passes must draw into the rays and end on the canvas")
        for p in self.passes:
            for texture in p.samplers.values():
                if texture != RAYS and texture not in self.textures:
                    raise ValueError(f"pass {p.name} samples {texture!r}, which is no texture")
        for t in self.textures.values():
            if t.per_frame and len(t.files) != self.loop_frames:
                raise ValueError("a per-frame texture must have a file per frame")
        if min(self.size) < 1 or self.supersample < 1 or self.fps <= 0 or self.exposure <= 0:
            raise ValueError("size, supersample, fps and exposure must be positive")

    def names(self) -> tuple[FileName, ...]:
        """Every file the manifest names."""
        shaders = {n for p in self.passes for n in (p.vertex, p.fragment)}
        buffers = {n for p in self.passes for n in (p.draw.vertices, p.draw.indices) if n}
        files = {f.file for t in self.textures.values() for f in t.files}
        return (*self.page, *sorted(shaders), *sorted(buffers), *sorted(files))


# --- the files, each written here (atomically) under the name this format gives it ------


def copy_in(source: Path, folder: Path, name: str) -> FileName:
    """``source``'s bytes as ``folder/name`` (a page file, a tiles export's atlas)."""
    write_bytes_atomic(folder / name, source.read_bytes())
    return FileName(name)


def frame_texture(name: str, frame: int) -> str:
    """The file of texture ``name`` (``wall_light:north``) at ``frame``."""
    return f"{name.replace(':', '_')}.{frame:04d}.png"


def write_png16(folder: Path, name: str, image: np.ndarray, offset: float) -> WebFile:
    """``image`` (float, (rows, cols[, 3]); a mono wall's (rows, cols, 1) too) minus
    ``offset`` as the 16-bit PNG ``folder/name``, over its peak: the file's scale."""
    shifted = np.asarray(image, np.float64) - offset
    if shifted.ndim == 3 and shifted.shape[2] == 1:
        shifted = shifted[..., 0]
    data, (scale,) = unorm16.encode_png(shifted, [((0, 0), (shifted.shape[1], shifted.shape[0]))])
    write_bytes_atomic(folder / name, data)
    return WebFile(FileName(name), scale, offset)


def write_raw(folder: Path, name: str, values: np.ndarray) -> FileName:
    """``values`` as the raw little-endian file ``folder/name`` (its dtype's bytes)."""
    write_bytes_atomic(folder / name, np.ascontiguousarray(values).tobytes())
    return FileName(name)


def atlas_file(codec: str) -> str:
    """The page's KTX2 file of a compressed tiles set's ``codec``."""
    return f"atlas.{codec}.ktx2"


def write_ktx2(folder: Path, texture: Texture, metadata: dict[str, str]) -> WebFile:
    """``texture`` as the KTX2 file :func:`atlas_file` names, each level a ZLIB
    stream (scheme 3), which the page inflates with DecompressionStream."""
    name = atlas_file(texture.codec)
    write_bytes_atomic(folder / name, encode_ktx2(texture, metadata, None,
                                                  zlib_level=ZLIB_LEVEL))
    return WebFile(FileName(name), 1.0, 0.0)


def write_shader(folder: Path, path: str, defines: dict[str, int], text: str) -> FileName:
    """A pass's stage as ``shaders/PATH`` (with its defines' names, when it has any)."""
    stem, _, ext = path.rpartition(".")
    name = "_".join([stem.replace("/", "_"), *(k.lower() for k in defines)]) + "." + ext
    (folder / SHADERS).mkdir(exist_ok=True)
    write_bytes_atomic(folder / SHADERS / name, text.encode())
    return FileName(f"{SHADERS}/{name}")


WEB = FolderKind("caustics-web", 2, "export web", WebManifest,
                 "re-run caustics export web with --out {folder}")  # the pool as a page
