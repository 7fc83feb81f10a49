"""``caustics export web``: the pool scene as a self-contained WebGL 2 page.

The page (caustics/exports/web_page/: index.html, pool.js; and common.js, the tiles
example page's decoder, from caustics/exports/examples/) draws what ``caustics
render pool --pool P --tiles T`` draws, with the same shader files as GLSL ES 3.00
(:func:`caustics.gl.sources.es_source`) and the floor's caustics looked up at
render time from the tiles export's atlases, table and scales.  Nothing of the
scene is restated here or in the page: the passes, their uniforms and samplers,
the geometry and the supersampling come from :mod:`caustics.scenes.pool`'s GL-free
functions, written into the folder's manifest (:mod:`caustics.formats.web`), and the
page sets each uniform by name.  Only what follows from the page's own camera is
computed there (:data:`caustics.formats.web.VIEW_QUANTITIES`); this module checks
that each per-picture uniform of the scene is one of those, by value, at the
preset views.

Files are compact: a compressed tiles set's blocks in one KTX2 file a codec (ZLIB
levels, which browsers inflate; the page loads one), or a unorm16 set's 16-bit PNG
atlases as they are, and the pool's albedo, water heights (the water mesh's samples
only) and normals and wall light as 16-bit PNGs with a scale and offset each (finer
than the half floats the page uploads).  The folder's size is that of the atlases
and the pool's water and walls: 196 MB for the default bake's 64 MiB set and 8x5
pool, 406 MB from its unorm16 set (measured, BENCHMARKS.md).  The page's last
pass averages each supersampled block and tone-maps it (glsl/web/resolve.frag,
caustics_tone at :data:`caustics.io.tone.SCENE_EXPOSURE`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.core.progress import ProgressFn
from caustics.core.shared import WALLS
from caustics.exports.tiles import EXAMPLES_DIR, ktx2_metadata
from caustics.formats import pool as pool_format
from caustics.formats import tiles as tiles_format
from caustics.formats import web as web_format
from caustics.formats.schema import FileName
from caustics.formats.web import (
    RAYS,
    WEB,
    WebAttribute,
    WebDraw,
    WebFile,
    WebFrame,
    WebManifest,
    WebOrbit,
    WebPass,
    WebSource,
    WebTexture,
    WebUniform,
    WebView,
)
from caustics.gl import sources
from caustics.scenes import pool_draw as draw
from caustics.scenes import pool_scene as scene
from caustics.scenes.camera import Camera

PAGE_DIR = Path(__file__).resolve().parent / "web_page"
RESOLVE = ("common/fullscreen.vert", "web/resolve.frag")   # the page's last pass
PAGE_SIZE = (640, 360)   # the page's default picture (CSS pixels), as render pool's
ORBIT_REACH = 4.0        # the orbit zooms out to this many times the farthest preset
EYE_CLEARANCE = 0.05     # m the orbit's eye keeps above the coping (render pool's check)
# Chromium's options for opening a page without a display (scripts/page_gif.py, the
# tests): WebGL 2 in software (SwiftShader), the files beside a page readable from
# file://, one device pixel per CSS pixel in sRGB, and the page's console on stderr.
HEADLESS_CHROMIUM = ("--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
                     "--enable-unsafe-swiftshader", "--allow-file-access-from-files",
                     "--virtual-time-budget=20000", "--force-device-scale-factor=1",
                     "--force-color-profile=srgb", "--hide-scrollbars",
                     "--enable-logging=stderr", "--v=0")


def export_web(pool_dir: str | Path, tiles_dir: str | Path, out: str | Path,
               albedo_image: Path | None = None,
               progress: ProgressFn | None = None, force: bool = False) -> WebManifest:
    """Write the web folder ``out`` of the pool at ``pool_dir`` lit by the tiles export
    at ``tiles_dir`` (of the pool's bake, every frame of the loop, unorm16), the
    floor's albedo ``albedo_image`` (None: pool tiles) as render pool lays it;
    everything is checked before a file is written.  ``force`` moves what a user added
    to an earlier ``out`` aside (:func:`caustics.formats.building`).  Returns the
    manifest."""
    out = formats.check_out(out, WEB, pool_dir, tiles_dir, force=force)
    with formats.reading(pool_dir, tiles_dir):
        pool = scene.read_pool(pool_dir, floor=False)
        tiles = scene.read_pool_tiles(tiles_dir, pool)
        if tiles.manifest.atlas.encoding == "float":
            raise CausticsError(f"tiles {tiles.path} are of encoding float; the page reads "
                                "a compressed set or 16-bit PNGs: export the tiles without "
                                "--encoding float")
        if sorted(pool.manifest.frames) != list(range(pool.manifest.loop_frames)):
            raise CausticsError(f"pool {pool.path} lacks frames of its loop, which the page "
                                "plays: make the pool with every frame")
        frames = list(range(pool.manifest.loop_frames))
        steps = len(frames) + 1
        if progress:
            progress(0, steps, "export web")
        albedo = scene.pool_albedo(scene.PoolRenderOptions(albedo=albedo_image, video=False),
                                   pool.geometry.size)
        with formats.building(out, WEB, (pool.path, tiles.path),
                              force=force) as staging:
            textures = {**_pool_textures(staging, pool, albedo, frames, progress, steps),
                        **_tiles_textures(staging, tiles)}
            passes, per_frame = _passes(staging, pool, tiles, albedo)
            manifest = WebManifest(
                page=_copy_page(staging), size=PAGE_SIZE, supersample=draw.SUPERSAMPLE,
                exposure=scene.EXPOSURE, loop_frames=len(frames),
                fps=pool.manifest.loop_frames / pool.params.surface.water.loop_seconds,
                views=_views(pool), orbit=_orbit(pool),
                frames=tuple(WebFrame(f, _time(pool, f), per_frame(f)) for f in frames),
                textures=textures, passes=passes,
                pool=WebSource(str(pool.path.resolve()), pool.manifest.bake.params_hash),
                tiles=WebSource(str(tiles.path.resolve()), tiles.manifest.bake.params_hash),
                bake=tiles.manifest.bake)
            formats.write_typed(staging, WEB, manifest)
            if progress:
                progress(steps, steps, "export web")
    return manifest


def folder_bytes(folder: Path) -> int:
    """The bytes of every file in ``folder`` (what a phone downloads)."""
    return sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())


def _time(pool: scene.Pool, frame: int) -> float:
    """s of the loop at ``frame`` (render pool's)."""
    return frame * pool.params.surface.water.loop_seconds / pool.manifest.loop_frames


def _copy_page(staging: Path) -> tuple[FileName, ...]:
    for name in web_format.PAGE_NAMES:
        # The PNG decoder is one file for both pages, kept with the tiles examples.
        folder = EXAMPLES_DIR if name == tiles_format.COMMON_JS else PAGE_DIR
        web_format.copy_in(folder / name, staging, name)
    return tuple(FileName(n) for n in web_format.PAGE_NAMES)


# --- Textures: TEXTURES' specs, in WebGL 2's formats -------------------------------


_FILTERS = {"NEAREST": "nearest", "LINEAR": "linear", "LINEAR_MIPMAP_LINEAR": "mipmap"}


def _texture(name: str, files: list[WebFile], size: tuple[int, int], channels: int,
             encoding: str = "png16", per_frame: bool = False, layers: int = 0,
             levels: int = 1, codecs: tuple[str, ...] = ()) -> WebTexture:
    """The texture ``name`` of :data:`caustics.scenes.pool_draw.TEXTURES` as the page uploads it:
    its filter, wrap and anisotropy; a 16-bit PNG as RGB16F when the spec is RGB or
    the file colour (a grey file broadcast), RGBA16F if it has mip levels (which
    WebGL 2 builds only in renderable formats), else R16F; a raw or KTX2 file as it
    is (``levels`` and ``codecs``: a KTX2 texture's)."""
    spec = draw.TEXTURES[name]
    colour = spec.format.startswith("RGB") or channels > 1
    components = channels if encoding != "png16" else \
        (4 if spec.mipmaps else 3) if colour else 1
    return WebTexture(size=size, channels=channels, components=components, encoding=encoding,
                      filter=_FILTERS[spec.min_filter],
                      wrap="repeat" if spec.wrap == "REPEAT" else "clamp",
                      anisotropy=spec.anisotropy, per_frame=per_frame, layers=layers,
                      levels=levels, codecs=codecs, files=tuple(files))


def _shape(image: np.ndarray) -> tuple[tuple[int, int], int]:
    """(width, height) and channels of an image (rows, cols[, channels])."""
    return (image.shape[1], image.shape[0]), 1 if image.ndim == 2 else image.shape[2]


def _pool_textures(staging: Path, pool: scene.Pool, albedo: np.ndarray, frames: list[int],
                   progress: ProgressFn | None, steps: int) -> dict[str, WebTexture]:
    """The albedo, and per frame the water's heights and normals and the walls' light."""
    textures = {"albedo": _texture("albedo", [web_format.write_png16(staging, "albedo.png",
                                                                     albedo, 0.0)],
                                   *_shape(albedo))}
    files: dict[str, list[WebFile]] = {}
    shapes: dict[str, tuple[tuple[int, int], int]] = {}
    step = draw.mesh_step(pool.geometry.vertices)
    for k, frame in enumerate(frames):
        entry = pool.manifest.frame(frame)
        water = pool_format.read_surface(pool.path, pool.manifest, entry)
        walls = pool_format.read_walls(pool.path, pool.manifest, entry)
        # Each file over its own range: heights from their lowest, normals from -1.
        low = float(water["height"].min())
        planes = {"height": (_mesh_samples(water["height"], step, low), low),
                  "normal": (water["normal"], -1.0),
                  **{f"wall_light:{w}": (walls[w], 0.0) for w in WALLS}}
        for name, (image, offset) in planes.items():
            file = web_format.frame_texture(name, frame)
            files.setdefault(name, []).append(web_format.write_png16(staging, file, image,
                                                                     offset))
            shapes[name] = _shape(image)
        if progress:
            progress(k + 1, steps, "export web")
    return {**textures, **{name: _texture(name, files[name], *shapes[name], per_frame=True)
                           for name in files}}


def _mesh_samples(height: np.ndarray, step: int, fill: float) -> np.ndarray:
    """``height`` with only the water mesh's samples (every ``step``-th row and column,
    the texels glsl/scenes/pool_water.vert fetches) kept, the rest ``fill``: a PNG of
    them is a sixteenth the bytes at step 4, and the page draws the same mesh."""
    kept = np.full_like(height, fill)
    kept[::step, ::step] = height[::step, ::step]
    return kept


def _atlas(staging: Path, tiles: draw.PoolTiles, entries: list) -> WebTexture:
    """The tiles export's atlas as the page loads it: a unorm16 set's 16-bit PNGs,
    copied, or a compressed set's blocks, each codec's (read and checked against
    tiles.json) in a KTX2 file the browser inflates (ZLIB)."""
    m = tiles.manifest
    if m.atlas.encoding == "unorm16":
        for entry in entries:
            web_format.copy_in(formats.member(tiles.path, entry.atlas, "export the tiles again"),
                               staging, entry.atlas)
        return _texture("caustics_atlas", [WebFile(e.atlas, 1.0, 0.0) for e in entries],
                        m.atlas.size_px, len(m.channels), layers=len(entries))
    files = [web_format.write_ktx2(staging, tiles_format.read_set(tiles.path, m, codec),
                                   ktx2_metadata(m.bake.params_hash))
             for codec in web_format.WEB_CODECS]
    return _texture("caustics_atlas", files, m.atlas.size_px, 1, "ktx2", layers=len(entries),
                    levels=m.atlas.levels, codecs=web_format.WEB_CODECS)


def _tiles_textures(staging: Path, tiles: draw.PoolTiles) -> dict[str, WebTexture]:
    """The tiles export's atlases (:func:`_atlas`), scales, table and means, and the
    pool's cells' variants (the variant cache)."""
    m = tiles.manifest
    entries = sorted(m.frames, key=lambda f: f.frame)
    atlas = _atlas(staging, tiles, entries)
    scales = np.array([e.scales for e in entries], dtype="<f4")     # [frame][variant]
    means = tiles.variant_means                                     # [frame][variant][3]
    table = tiles_format.read_table(tiles.path, m).astype("<i4")    # [row][texel][4]
    rgba = np.concatenate([means, np.zeros(means.shape[:2] + (1,), "f4")], axis=2)
    cells = np.ascontiguousarray(tiles.variants, "<i4")              # [row][col]
    for name, values in (("scales.f32", scales), ("means.f32", rgba), ("table.i32", table),
                         ("variants.i32", cells)):
        web_format.write_raw(staging, name, values)
    size = (len(m.variants), len(entries))
    return {
        "caustics_variant_cache": _texture(
            "caustics_variant_cache", [WebFile(FileName("variants.i32"), 1.0, 0.0)],
            (cells.shape[1], cells.shape[0]), 1, "i32"),
        "caustics_atlas": atlas,
        "caustics_scales": _texture("caustics_scales", [WebFile(FileName("scales.f32"), 1.0, 0.0)],
                                    size, 1, "f32"),
        "caustics_means": _texture("caustics_means", [WebFile(FileName("means.f32"), 1.0, 0.0)],
                                   size, 4, "f32"),
        "caustics_table": _texture("caustics_table", [WebFile(FileName("table.i32"), 1.0, 0.0)],
                                   (table.shape[1], table.shape[0]), 4, "i32"),
    }


# --- Passes and uniforms -------------------------------------------------------------


_UNIFORM = re.compile(r"^\s*uniform\s+(?:(?:lowp|mediump|highp)\s+)?(\w+)\s+(\w+)", re.M)


def uniform_types(source: str) -> dict[str, str]:
    """The GLSL type of each uniform a shader's text declares."""
    return {name: kind for kind, name in _UNIFORM.findall(source)}


def _uniform(types: dict[str, str], name: str, value: object) -> WebUniform:
    """``value`` as :class:`WebUniform`: arrays (lists of values) keep their length."""
    if name not in types:
        raise CausticsError(f"uniform {name} is not in the pool's shaders: the code and "
                            "glsl/ disagree")
    array = isinstance(value, list)
    kind = f"{types[name]}[{len(value)}]" if array else types[name]
    return WebUniform(kind, tuple(float(v) for v in np.asarray(value, np.float64).ravel()))


def _quantities(camera: Camera, picture_size: tuple[int, int]) -> dict[str, tuple]:
    """What the page computes per picture (VIEW_QUANTITIES), as the scene gives it."""
    matrix = draw.view_matrix(camera, picture_size)
    return {"view_projection": tuple(matrix.ravel()),
            "inverse_view_projection": tuple(np.linalg.inv(matrix).ravel()),
            "eye": tuple(camera.eye),
            "viewport": tuple(v * draw.SUPERSAMPLE for v in picture_size)}


def _same(a: object, b: object) -> bool:
    x, y = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return x.shape == y.shape and bool(np.allclose(x, y, rtol=1e-6, atol=1e-9))


def _passes(staging: Path, pool: scene.Pool, tiles: draw.PoolTiles, albedo: np.ndarray
            ) -> tuple[tuple[WebPass, ...], Callable[[int], dict[str, dict[str, WebUniform]]]]:
    """The pool's passes (lookup on) and the page's last one; and ``per_frame(f)``, the
    uniforms by pass that change with the frame (:func:`_classified`)."""
    g = pool.geometry
    sizes = [PAGE_SIZE, (PAGE_SIZE[0] + 2, PAGE_SIZE[1] + 1)]
    cases = [(c, s) for c in (scene.preset_camera(g, p, scene.NO_CAMERA) for p in scene.PRESETS)
             for s in sizes]
    statics = [(draw.scene_uniforms(g, tiles, s), _quantities(cases[0][0], s)) for s in sizes]
    mean = albedo.mean(axis=(0, 1), dtype=np.float64)

    def views(camera: Camera, size: tuple[int, int], frame: int) -> dict:
        time_s = _time(pool, frame)
        exitance = draw.floor_exitance(mean, tiles.floor_irradiance(time_s))
        return draw.view_uniforms(g, camera, size, time_s, exitance, True)

    pictures = [(views(c, s, 0), _quantities(c, s)) for c, s in cases]
    buffers, samplers = draw.pool_buffers(g), draw.pool_samplers(True)
    passes, frame_names, types_of = [], {}, {}
    for p in draw.pool_passes(True):
        stages = (p.vertex, p.fragment)
        texts = [sources.es_source(path, p.defines) for path in stages]
        vertex, fragment = (web_format.write_shader(staging, path, p.defines, text)
                            for path, text in zip(stages, texts, strict=True))
        types_of[p.name] = {**uniform_types(texts[0]), **uniform_types(texts[1])}
        static, view, frame_names[p.name] = _classified(p.name, types_of[p.name], statics,
                                                        pictures)
        passes.append(WebPass(
            name=p.name, vertex=vertex, fragment=fragment, target="rays",
            depth_test=p.depth_test, uniforms=static, view=view, samplers=samplers[p.name],
            draw=_draw(staging, p.name, buffers[p.name])))
    passes.append(_resolve_pass(staging))

    def per_frame(frame: int) -> dict[str, dict[str, WebUniform]]:
        values = views(*cases[0], frame)
        return {name: {u: _uniform(types_of[name], u, values[name][u]) for u in uniforms}
                for name, uniforms in frame_names.items() if uniforms}

    return tuple(passes), per_frame


Case = tuple[dict[str, dict[str, object]], dict[str, tuple]]   # (uniforms by pass, quantities)


def _classified(pass_name: str, types: dict[str, str], statics: list[Case],
                pictures: list[Case]) -> tuple[dict[str, WebUniform], dict[str, str], list[str]]:
    """A pass's uniforms split for the page: ``statics`` (scene_uniforms at two picture
    sizes) and ``pictures`` (view_uniforms at two views and sizes, frame 0), each with
    the page's quantities there.  A uniform that changes across them must equal one of
    the page's view quantities in each; one that does not is static (scene_uniforms)
    or the frame's (view_uniforms: it may change only with the frame)."""
    static, view, frame = {}, {}, []
    for cases, constant in ((statics, static), (pictures, None)):
        for name, value in cases[0][0][pass_name].items():
            if all(_same(value, uniforms[pass_name][name]) for uniforms, _ in cases):
                if constant is None:
                    frame.append(name)
                else:
                    constant[name] = _uniform(types, name, value)
            else:
                view[name] = _quantity(pass_name, name, [(u[pass_name][name], q)
                                                         for u, q in cases])
    return static, view, frame


def _quantity(pass_name: str, name: str, cases: list[tuple[object, dict[str, tuple]]]) -> str:
    """The view quantity equal to a uniform's value in every case (value, quantities)."""
    for quantity in web_format.VIEW_QUANTITIES:
        if all(_same(value, q[quantity]) for value, q in cases):
            return quantity
    raise CausticsError(f"uniform {name} of the pool's {pass_name} pass changes with the "
                        "camera or the picture but is none of what the page computes "
                        f"({', '.join(web_format.VIEW_QUANTITIES)}): caustics.exports.web "
                        "and caustics.scenes.pool disagree")


def _draw(staging: Path, pass_name: str, buffers: draw.DrawBuffers) -> WebDraw:
    """A pass's buffers as raw files: float32 vertices, uint32 indices."""
    vertices = indices = None
    if buffers.vertices is not None:
        vertices = web_format.write_raw(staging, f"{pass_name}.f32",
                                        buffers.vertices.astype("<f4"))
    if buffers.indices is not None:
        indices = web_format.write_raw(staging, f"{pass_name}.u32",
                                       buffers.indices.astype("<u4"))
    offsets = np.cumsum([0, *(n for _, n in buffers.attributes)])
    attributes = tuple(WebAttribute(a, n, int(o))
                       for (a, n), o in zip(buffers.attributes, offsets, strict=False))
    count = buffers.count if buffers.indices is None else int(buffers.indices.size)
    return WebDraw(count=count, vertices=vertices, stride=int(offsets[-1]),
                   attributes=attributes, indices=indices)


def _resolve_pass(staging: Path) -> WebPass:
    """The page's last pass: the rays' blocks averaged and tone-mapped onto the canvas."""
    vertex, fragment = RESOLVE
    texts = [sources.es_source(vertex), sources.es_source(fragment)]
    types = {**uniform_types(texts[0]), **uniform_types(texts[1])}
    return WebPass(
        name="resolve", vertex=web_format.write_shader(staging, vertex, {}, texts[0]),
        fragment=web_format.write_shader(staging, fragment, {}, texts[1]), target="canvas",
        depth_test=False,
        uniforms={"u_supersample": _uniform(types, "u_supersample", draw.SUPERSAMPLE),
                  "u_exposure": _uniform(types, "u_exposure", scene.EXPOSURE)},
        view={}, samplers={"u_rays": RAYS},
        draw=WebDraw(count=3, vertices=None, stride=0, attributes=(), indices=None))


def _views(pool: scene.Pool) -> dict[str, WebView]:
    cameras = {p: scene.preset_camera(pool.geometry, p, scene.NO_CAMERA) for p in scene.PRESETS}
    return {p: WebView(c.eye, c.target, c.fov_deg) for p, c in cameras.items()}


def _orbit(pool: scene.Pool) -> WebOrbit:
    """The orbit's limits: above the coping (render pool's camera check), out to
    ORBIT_REACH times the farthest preset's distance, the scene's clip distances."""
    reach = max(float(np.linalg.norm(np.subtract(v.eye, v.target)))
                for v in _views(pool).values())
    return WebOrbit(min_eye_z=pool.geometry.freeboard + draw.COPING_RISE + EYE_CLEARANCE,
                    max_distance=min(ORBIT_REACH * reach, draw.FAR / 2),
                    near=draw.NEAR, far=draw.FAR)
