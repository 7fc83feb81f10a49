"""The pool render: a finished pool (``caustics pool``) seen through a camera, as in
Figures 7 and 8 of Stam 1997, every frame into a render folder.

The pool's folder holds everything but the camera: per frame the floor's and
the walls' caustic irradiance and the water surface, and in its manifest the
box (``world_size``, the walls' places) and the bake's light (depth, sun, ior,
absorption, loop).  :mod:`caustics.pool_scene` draws it (GL); the files are
written by :mod:`caustics.formats.render`.  Light: the water's Beer-Lambert
absorption is the bake's, or DEFAULT_ABSORPTION when the bake had none (then
only the view ray and the sky light are tinted: the caustic maps keep their
clear-water light).  Pictures are tone-mapped at one fixed EXPOSURE, so frames,
renders and cameras compare.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import ExitStack, nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import formats, optics
from .albedo import load_albedo, pool_tiles
from .bake import BakeParams
from .bake_dir import check_frames
from .camera import Camera
from .context import GL
from .errors import CausticsError
from .formats import pool as pool_format
from .formats import render as render_format
from .pool_scene import PoolFrame, PoolGeometry, PoolRenderer, WallPlace
from .progress import ProgressFn

PRESETS = ("fig7", "fig8")
# 1/m (R, G, B): clear pool water, where the bake's absorption is zero (pure water
# absorbs about 0.35, 0.06, 0.01 /m at 650, 550, 450 nm).
DEFAULT_ABSORPTION = (0.35, 0.06, 0.015)
# Linear multiplier on radiance before png.tonemap: a white diffuse surface under
# an overhead sun (radiance 1/pi) is exposed to 1, a light grey.
EXPOSURE = math.pi
ALBEDO_PIXELS_PER_M = 256   # the tile albedo's resolution: 3 pixels per grout line
MAX_ALBEDO_SIDE = 4096      # pixels: larger floors get a coarser albedo
MAX_PICTURE_SIDE = 8192     # pixels a side of a rendered frame
MAX_FLOOR_SIDE = 4096       # pixels: larger floors are drawn from a coarser MIP level


@dataclass(frozen=True)
class PoolRenderOptions:
    """``size`` (width, height) pixels, ``frames`` of the pool (None: all it has),
    ``camera`` (None: the ``preset`` view, "fig7" the whole pool from its south-west
    corner or "fig8" a close-up of the far wall), ``albedo`` an image laid over the
    floor and repeated on the walls (None: square pool tiles), ``video`` the MP4
    and GIF."""

    size: tuple[int, int] = (640, 360)
    frames: list[int] | None = None
    camera: Camera | None = None
    preset: str = "fig7"
    albedo: Path | None = None
    video: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.size, (tuple, list)) or len(self.size) != 2 or not all(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_PICTURE_SIDE
                for v in self.size):
            raise CausticsError(f"picture size {self.size!r} must be (width, height) pixels, "
                                f"1 to {MAX_PICTURE_SIDE} each: use e.g. --size 640x360")
        if not isinstance(self.video, bool):
            raise CausticsError(f"video {self.video!r} must be True or False")
        if self.video:
            render_format.check_video_size(*self.size)
        if self.preset not in PRESETS:
            raise CausticsError(f"camera preset {self.preset!r} is unknown: use one of "
                                f"{', '.join(PRESETS)}")
        if self.camera is not None and not isinstance(self.camera, Camera):
            raise CausticsError(f"camera {self.camera!r} must be a caustics.camera.Camera "
                                "(or None for the preset)")


@dataclass(frozen=True)
class Pool:
    """A finished pool folder read back: its manifest, the bake's parameters and the
    box the renderer draws."""

    path: Path
    manifest: dict
    params: BakeParams
    geometry: PoolGeometry

    @property
    def absorption_source(self) -> str:
        """Whose absorption the water has: "bake" or "default" (DEFAULT_ABSORPTION)."""
        return "bake" if max(self.params.absorption) > 0 else "default"


def read_pool(pool_dir: str | Path) -> Pool:
    """The pool at ``pool_dir``, checked to have what a render needs (walls, surface)."""
    path = Path(pool_dir)
    manifest = pool_format.read_scene_pool(path, "a render")
    try:
        params = BakeParams.from_dict(manifest["bake"]["params"])
        geometry = _geometry(manifest, params)
        files = {int(r["frame"]): r for r in manifest["files"]}
        needed = ["floor_exr", "surface_height", "surface_normal",
                  *(f"wall_{w}_exr" for w in geometry.walls)]
        missing = [key for record in files.values() for key in needed if key not in record]
        if missing:
            raise KeyError(missing[0])
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise CausticsError(f"{path / formats.MANIFEST} is corrupt ({exc!r} missing or "
                            f"malformed): {pool_format.REDO_POOL}") from exc
    return Pool(path, {**manifest, "files": files}, params, geometry)


def _geometry(manifest: dict, params: BakeParams) -> PoolGeometry:
    """The box and its light from a pool's manifest and its bake's parameters; the
    view ray refracts with the bake's index (the yellow one of an RGB bake)."""
    walls = {name: WallPlace(tuple(w["left"]), tuple(w["u"]), tuple(w["normal"]),
                             float(w["length_m"]))
             for name, w in ((n, manifest["walls"][n]) for n in manifest["walls"]["order"])}
    absorption = params.optics().absorption if max(params.absorption) > 0 \
        else DEFAULT_ABSORPTION
    sun = optics.sun_direction(params.sun_elevation, params.sun_azimuth)
    return PoolGeometry(
        size=tuple(float(v) for v in manifest["world_size"]), depth=params.depth,
        freeboard=float(manifest.get("freeboard", 0.0)),
        vertices=tuple(int(v) for v in manifest["surface_vertices"]), walls=walls,
        wall_image_depth=manifest["walls"]["north"]["pixels"][1] * params.pixel_size,
        to_sun=tuple(-c for c in sun), ior=optics.WATER_IOR if params.rgb else params.ior,
        absorption=tuple(np.broadcast_to(absorption, 3).tolist()))


def preset_camera(geometry: PoolGeometry, preset: str) -> Camera:
    """The ``preset`` view of a pool: "fig7" from above its south-west corner,
    looking down across it at the far (north-east) corner, the whole pool in view;
    "fig8" a close-up from above the water of the floor and the far (north) wall."""
    w, length = geometry.size
    d, span = geometry.depth, max(geometry.size)
    if preset == "fig7":
        return Camera((-0.18 * w, -0.4 * length, geometry.freeboard + 0.55 * span),
                      (0.6 * w, 0.62 * length, -d), 45.0)
    return Camera((0.45 * w, 0.45 * length, 0.35 * d + 0.15 * span),
                  (0.55 * w, 0.95 * length, -0.6 * d), 45.0)


def check_camera(geometry: PoolGeometry, camera: Camera) -> None:
    """CausticsError unless the eye is above the water and the deck (the render
    looks into the pool from the air)."""
    x, y, z = camera.eye
    w, length = geometry.size
    inside = 0.0 <= x <= w and 0.0 <= y <= length
    if z < -geometry.depth:
        raise CausticsError(f"camera eye {camera.eye} is under the pool's floor "
                            f"(z = {-geometry.depth:g} m): put it above the water, z > 0")
    top = 0.0 if inside else geometry.freeboard
    if z <= top:
        where = "in the water" if inside else "under the deck"
        raise CausticsError(f"camera eye {camera.eye} is {where} (z must exceed {top:g} m "
                            "there): the render looks into the pool from the air")


def pool_albedo(options: PoolRenderOptions, size: tuple[float, float]) -> np.ndarray:
    """The floor's albedo image (walls repeat it): the option's image, or pool tiles."""
    if options.albedo is not None:
        return load_albedo(options.albedo)
    density = min(ALBEDO_PIXELS_PER_M, int(MAX_ALBEDO_SIDE / max(size)))
    return pool_tiles(*size, max(density, 1))


def _frames(pool: Pool, wanted: list[int] | None) -> list[int]:
    have = sorted(pool.manifest["files"])
    frames = check_frames(have if wanted is None else list(wanted), pool.manifest["loop_frames"])
    missing = [f for f in frames if f not in pool.manifest["files"]]
    if missing:
        raise CausticsError(f"frame {missing[0]} is not in pool {pool.path} (it has frames "
                            f"{have[0]}-{have[-1]} of {len(have)}): choose --frames among "
                            "them, or make the pool with all frames")
    return frames


def _frame_inputs(pool: Pool, frame: int) -> PoolFrame:
    """The pool's files of ``frame`` as the renderer's RGB inputs."""
    record, channels = pool.manifest["files"][frame], tuple(pool.manifest["channels"])

    def rgb(image: np.ndarray) -> np.ndarray:
        return np.broadcast_to(image, image.shape[:2] + (3,))

    walls = pool_format.read_walls(pool.path, record, channels, tuple(pool.geometry.walls))
    water = pool_format.read_surface(pool.path, record)
    floor = pool_format.read_floor(pool.path, record, channels, MAX_FLOOR_SIDE)
    return PoolFrame(rgb(floor),
                     {name: rgb(image) for name, image in walls.items()},
                     water["height"], water["normal"])


def render_pool(gl: GL, pool_dir: str | Path, out: str | Path,
                options: PoolRenderOptions = PoolRenderOptions(),
                progress: ProgressFn | None = None) -> dict:
    """Render the pool at ``pool_dir`` for the selected frames into the render folder
    ``out``; everything is checked before a file is written.  Returns the manifest."""
    pool = read_pool(pool_dir)
    camera = options.camera or preset_camera(pool.geometry, options.preset)
    check_camera(pool.geometry, camera)
    frames = _frames(pool, options.frames)
    out = formats.check_out(out, formats.RENDER, pool.path)
    albedo = pool_albedo(options, pool.geometry.size)
    fps = pool.manifest["loop_frames"] / pool.params.surface.water.loop_seconds
    if progress:  # everything is checked: the progress line starts
        progress(0, len(frames), "render pool")
    with ExitStack() as gl_objects:
        renderer = PoolRenderer(gl.ctx, pool.geometry, albedo, options.size)
        gl_objects.callback(renderer.release)
        with formats.building(out, formats.RENDER, (pool.path,)) as staging:
            with (render_format.LoopVideo(staging, fps, options.size) if options.video
                  else nullcontext()) as video:
                records = [_frame(renderer, pool, camera, frame, staging, video)
                           for frame in _counted(frames, progress)]
                videos = video.close() if video is not None else None
            manifest = _manifest(pool, camera, options, frames, fps, records, videos)
            render_format.write_render_manifest(staging, manifest)
    return {"kind": formats.RENDER.name, "version": formats.RENDER.version, **manifest}


def _counted(frames: list[int], progress: ProgressFn | None) -> Iterator[int]:
    """``frames``, reporting each one done to ``progress``."""
    for k, frame in enumerate(frames):
        yield frame
        if progress:
            progress(k + 1, len(frames), "render pool")


def _frame(renderer: PoolRenderer, pool: Pool, camera: Camera, frame: int, out: Path,
           video: render_format.LoopVideo | None) -> dict:
    """Render, write and (to ``video``) add one frame; its manifest entry."""
    picture = renderer.render(camera, _frame_inputs(pool, frame))
    names, srgb = render_format.write_frame(out, frame, picture, EXPOSURE)
    if video is not None:
        video.add(srgb)
    return {"frame": frame, **names}


def _manifest(pool: Pool, camera: Camera, options: PoolRenderOptions, frames: list[int],
              fps: float, records: list[dict], videos: dict | None) -> dict:
    g = pool.geometry
    return {"scene": "pool", "pool": str(pool.path.resolve()),
            "pool_bake_hash": pool.manifest["bake"]["params_hash"],
            "camera": {"eye": list(camera.eye), "target": list(camera.target),
                       "fov_deg": camera.fov_deg,
                       "preset": None if options.camera else options.preset},
            "size": list(options.size), "frames": frames,
            "loop_frames": pool.manifest["loop_frames"], "fps": fps,
            "exposure": EXPOSURE, "radiance": "relative to the sun's irradiance, per sr",
            "albedo": str(options.albedo) if options.albedo else "pool tiles",
            "absorption": list(g.absorption), "absorption_source": pool.absorption_source,
            "ior": g.ior, "video": videos, "files": records}
