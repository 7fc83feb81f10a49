"""The pool scene as read from its folders, GL-free: a finished pool
(:func:`read_pool`) and the tiles export that lights its floor at render time
(:func:`read_pool_tiles`), a render's options (:class:`PoolRenderOptions`), the
preset cameras of Figures 7 and 8 (:func:`preset_camera`) and each frame's inputs
(:func:`frame_inputs`).  :mod:`caustics.scenes.pool` draws it with GL; the exports
that show the same scene (glTF, Blender, the web page) read it from here and
:mod:`caustics.scenes.pool_draw`, and load no GL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.core.frames import check_frames
from caustics.core.shared import MAX_REACH, WALLS
from caustics.formats import pool as pool_format
from caustics.formats import render as render_format
from caustics.formats.pool import PoolManifest
from caustics.formats.tiles import TILES
from caustics.io import tone
from caustics.light import optics
from caustics.model.params import BakeParams
from caustics.scenes.albedo import load_albedo, pool_tiles
from caustics.scenes.camera import Camera
from caustics.scenes.pool_draw import (
    COPING_RISE,
    COPING_WIDTH,
    FAR,
    PoolGeometry,
    PoolTiles,
    WallPlace,
    view_matrix,
)

PRESETS = ("fig7", "fig8")
EXPOSURE = tone.SCENE_EXPOSURE   # the scenes' one exposure rule (caustics.io.tone)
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
    and GIF, ``tiles`` a tiles export of the pool's bake that lights the floor at
    render time (None: the pool's floor images)."""

    size: tuple[int, int] = (640, 360)
    frames: list[int] | None = None
    camera: Camera | None = None
    preset: str = "fig7"
    albedo: Path | None = None
    video: bool = True
    tiles: Path | None = None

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
            raise CausticsError(f"camera {self.camera!r} must be a caustics.scenes.camera.Camera "
                                "(or None for the preset)")


@dataclass(frozen=True)
class Pool:
    """A finished pool folder read back: its manifest, the bake's parameters and the
    box the renderer draws."""

    path: Path
    manifest: PoolManifest
    params: BakeParams
    geometry: PoolGeometry


def read_pool(pool_dir: str | Path, floor: bool = True) -> Pool:
    """The pool at ``pool_dir``, checked to have what a render needs (walls, surface)
    and the files it reads: every frame's wall and surface EXRs, and its floor EXR
    if ``floor`` (a render lit by a tiles export needs none)."""
    path = Path(pool_dir)
    manifest, params = pool_format.read_scene_pool(path, "a render",
                                                   lambda m: m.scene_names(floor))
    return Pool(path, manifest, params, _geometry(manifest, params))


def _geometry(manifest: PoolManifest, params: BakeParams) -> PoolGeometry:
    """The box and its light from a pool's manifest (which has walls and a surface)
    and its bake's parameters."""
    walls = {name: WallPlace(w.left, w.u, w.normal, w.length_m)
             for name, w in ((n, manifest.walls.entry(n)) for n in WALLS)}
    sun = optics.sun_direction(params.sun_elevation, params.sun_azimuth)
    return PoolGeometry(
        size=manifest.world_size, depth=params.depth, freeboard=manifest.freeboard,
        vertices=manifest.surface_vertices, walls=walls,
        wall_image_depth=manifest.walls.north.pixels[1] * params.pixel_size,
        to_sun=tuple(-c for c in sun), ior=params.viewing_ior,
        absorption=params.viewing_absorption)


# Figure 7's view: from the pool's centre towards the eye (south-west and above), and
# how far: the nearest eye that shows the coping's four outer corners within
# FIG7_FIT of the picture's half-width and half-height at FIG7_ASPECT.
FIG7_TOWARDS_EYE = (-0.42, -0.62, 0.66)
FIG7_FIT = 0.92
FIG7_ASPECT = (16, 9)   # width, height: the default --size's (640x360)
# How an export without --camera (web, blender) ends the refusal of a pool Figure 7
# cannot hold.
NO_CAMERA = "make the pool with a lower --freeboard (this export takes no --camera)"


def preset_camera(geometry: PoolGeometry, preset: str,
                  fix: str = "give --camera") -> Camera:
    """The ``preset`` view of a pool: "fig7" from above its south-west corner,
    looking down across it at its centre, the whole pool and its coping in view (a
    16:9 picture; :data:`FIG7_FIT`); "fig8" a close-up from above the water of the
    floor and the far (north) wall.  ``fix`` ends the refusal of a pool Figure 7
    cannot hold (the caller's own option)."""
    w, length = geometry.size
    d, span = geometry.depth, max(geometry.size)
    if preset == "fig7":
        return _fig7(geometry, fix)
    return Camera((0.45 * w, 0.45 * length, 0.35 * d + 0.15 * span),
                  (0.55 * w, 0.95 * length, -0.6 * d), 45.0)


def _fig7(geometry: PoolGeometry, fix: str) -> Camera:
    """Figure 7's camera: its distance found by bisection (the corners' reach in the
    picture shrinks as the eye backs away), then its target moved on the water's
    plane to where the corners' middle in the picture looks, and fitted again, so
    the pool sits in the middle of the picture."""
    w, length = geometry.size
    grow, lip = COPING_WIDTH, geometry.freeboard + COPING_RISE
    corners = np.array([[x, y, lip, 1.0] for x in (-grow, w + grow)
                        for y in (-grow, length + grow)])
    towards = np.array(FIG7_TOWARDS_EYE) / np.linalg.norm(FIG7_TOWARDS_EYE)

    def camera(target: np.ndarray, distance: float) -> Camera:
        return Camera(tuple(float(c) for c in target + distance * towards),
                      tuple(float(c) for c in target), 45.0)

    def seen(view: Camera) -> np.ndarray | None:
        clip = corners @ view_matrix(view, FIG7_ASPECT)
        return clip[:, :2] / clip[:, 3:] if np.all(clip[:, 3] > 0) else None

    target = np.array([w / 2, length / 2, 0.0])
    # Far enough back for any box: its walls may stand far above the water (freeboard).
    farthest = 100.0 * max(w, length, lip)
    for _ in range(4):   # the middle moves less each time; 4 leave it within a pixel
        near, far = 0.0, farthest
        for _ in range(40):  # to 1e-12 of the far bound: centimetres for any pool
            mid = 0.5 * (near + far)
            ndc = seen(camera(target, mid))
            near, far = (near, mid) if ndc is not None and np.abs(ndc).max() <= FIG7_FIT \
                else (mid, far)
        view = camera(target, far)
        corners_seen = seen(view)
        if corners_seen is None or np.abs(corners_seen).max() > FIG7_FIT:
            raise CausticsError(f"Figure 7's view cannot hold a {w:g} x {length:g} m pool "
                                f"whose walls rise {geometry.freeboard:g} m: {fix}")
        middle = (corners_seen.min(axis=0) + corners_seen.max(axis=0)) / 2
        aspect = FIG7_ASPECT[0] / FIG7_ASPECT[1]
        half = math.tan(math.radians(view.fov_deg) / 2)
        basis = view.view().astype(np.float64)[:3, :3]   # the camera's axes as columns
        ray = basis @ np.array([middle[0] * half * aspect, middle[1] * half, -1.0])
        target = np.array(view.eye) + ray * (-view.eye[2] / ray[2])
    return view


def check_camera(geometry: PoolGeometry, camera: Camera) -> None:
    """CausticsError unless the eye is above the water and the deck (the render
    looks into the pool from the air)."""
    x, y, z = camera.eye
    w, length = geometry.size
    # The farthest point of the box must lie within the far clip, or the pool is cut.
    reach = math.dist(camera.eye, (w / 2, length / 2, -geometry.depth / 2)) \
        + math.hypot(w, length, geometry.depth) / 2
    if reach > FAR:
        raise CausticsError(f"camera eye {camera.eye} is {reach:.4g} m from the pool's far "
                            f"side, beyond the {FAR:g} m the render draws: move the camera "
                            "closer")
    inside = 0.0 <= x <= w and 0.0 <= y <= length
    if z < -geometry.depth:
        raise CausticsError(f"camera eye {camera.eye} is under the pool's floor "
                            f"(z = {-geometry.depth:g} m): put it above the water, z > 0")
    top = 0.0 if inside else geometry.freeboard + COPING_RISE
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


def pool_frames(pool: Pool, wanted: list[int] | None) -> list[int]:
    """``wanted`` frames of ``pool`` (None: all it has), checked to be among them."""
    have = sorted(pool.manifest.frames)
    frames = check_frames(have if wanted is None else list(wanted), pool.manifest.loop_frames)
    missing = [f for f in frames if f not in have]
    if missing:
        raise CausticsError(f"frame {missing[0]} is not in pool {pool.path} (it has frames "
                            f"{have[0]}-{have[-1]} of {len(have)}): choose --frames among "
                            "them, or make the pool with all frames")
    return frames


def read_pool_tiles(tiles_dir: str | Path, pool: Pool, light: bool = True) -> PoolTiles:
    """The tiles export at ``tiles_dir`` (``tiles.json``, :data:`caustics.formats.tiles.TILES`)
    checked to light ``pool``'s floor: the same bake (params hash), the render-time
    mapping's files, every frame of the loop (the lookup blends frame f with f + 1),
    and a pool laid from a seed; with ``light`` its atlases decoded for the floor's
    mean light (without, the renderer takes it from the atlases it uploads).
    CausticsError (one line) otherwise."""
    path, m = Path(tiles_dir), pool.manifest
    if m.seed is None or m.origin is None:
        raise CausticsError(f"pool {pool.path} is periodic (made with --periodic), but "
                            "the tiles export lights the cells of a seed's tiling: make the "
                            "pool with --seed (render pool also draws a periodic pool from "
                            "its own floor images, without --tiles)")
    manifest = formats.read_typed(path, TILES)
    if manifest.bake.params_hash != m.bake.params_hash:
        raise CausticsError(f"tiles {path} are of bake {manifest.bake.params_hash}, but pool "
                            f"{pool.path} of bake {m.bake.params_hash}: export the pool's "
                            f"bake (caustics export tiles --bake {m.bake.path} --out DIR)")
    if manifest.mapping is None:
        raise CausticsError(f"tiles {path} have no render-time mapping (tiles.json's mapping "
                            "is null): bake with a corner scheme the mapping reads")
    have = sorted(f.frame for f in manifest.frames)
    if have != list(range(manifest.loop_frames)):
        missing = sorted(set(range(manifest.loop_frames)) - set(have))
        raise CausticsError(f"tiles {path} lack frame {missing[0]} of the "
                            f"{manifest.loop_frames}-frame loop, which the render looks up "
                            f"(frames blend into the next): export every frame "
                            f"(caustics export tiles --bake {m.bake.path} --out {path})")
    row, col = m.origin
    columns, rows = m.size
    tiles = PoolTiles(path, manifest, m.seed, (col, row, col + columns, row + rows), None,
                      np.pad(np.asarray(m.variants, np.int32), MAX_REACH))
    if not light:
        return tiles
    light = np.zeros((manifest.loop_frames, len(manifest.variants), 3), np.float32)
    for entry in manifest.frames:  # each variant's light over its cell, as tiles.json has it
        light[entry.frame, :, :len(manifest.channels)] = entry.means
    return tiles.lit(light)


@dataclass(frozen=True)
class PoolFrame:
    """One frame's inputs: its frame of the loop, floor (None when a tiles export
    lights it) and wall irradiance (rows, cols, 3), the surface's height (rows,
    cols) and normals (rows, cols, 3) on its vertex grid."""

    index: int
    floor: np.ndarray | None
    walls: dict[str, np.ndarray]
    height: np.ndarray
    normal: np.ndarray


def frame_inputs(pool: Pool, frame: int, floor: bool) -> PoolFrame:
    """The pool's files of ``frame`` as the renderer's RGB inputs (the floor's only if
    ``floor``)."""
    manifest = pool.manifest
    entry = manifest.frame(frame)

    def rgb(image: np.ndarray) -> np.ndarray:
        return np.broadcast_to(image, image.shape[:2] + (3,))

    walls = pool_format.read_walls(pool.path, manifest, entry)
    water = pool_format.read_surface(pool.path, manifest, entry)
    image = pool_format.read_floor(pool.path, manifest, entry, MAX_FLOOR_SIDE) if floor else None
    return PoolFrame(frame, None if image is None else rgb(image),
                     {name: rgb(image) for name, image in walls.items()},
                     water["height"], water["normal"])
