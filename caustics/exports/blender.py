"""``caustics export blender``: a pool folder's whole loop as an animated Blender scene.

The export folder (:mod:`caustics.formats.blender`) holds ``pool.blend`` and the
image sequences it reads by paths relative to itself (``//floor/floor.0000.exr``),
so the folder can be moved or sent whole.  The images are the pool's own, read
back checked against its manifest and written again for Blender: the floor's and
walls' irradiance as half-float EXRs (the floor at its first MIP level of at most
:data:`MAX_FLOOR_SIDE` a side), and the water's height and normal maps, whose
channels Blender does not read as the pool names them, as ``Y`` and ``R G B``.

The scene itself is built with ``bpy`` (Blender as a Python module, the optional
extra ``caustics[blender]``) by :mod:`caustics.exports.blender_scene`, which only
this module imports, and only once bpy has loaded; importing this module loads no
bpy, so ``caustics`` works without it.  The add-on
(``caustics/exports/blender_addon.py``) calls :func:`export_blender` from inside
Blender, where it builds the same scene into the open file.

Light: the caustic maps hold the light the sun puts on the floor and walls through
the moving water, which a path tracer cannot find from the camera (a sun is a
point in the sky, and the water a sharp refractor), so the floor and walls emit
what a diffuse tile of their albedo lit by that irradiance would reflect:
``albedo x E x sun_strength / pi`` (the emission strength follows the sun lamp's
strength).  The water, a clear refractor, casts the sun's shadow, so the sun lamp
lights the water's glints and what stands above it, and the caustics are not
counted twice.
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager, redirect_stderr, redirect_stdout
from pathlib import Path
from types import ModuleType

import numpy as np

from caustics import formats
from caustics.core.errors import CausticsError, RunFailure
from caustics.core.interrupts import deferred
from caustics.core.progress import ProgressFn
from caustics.exports import gltf
from caustics.formats import blender as blender_format
from caustics.formats import pool as pool_format
from caustics.formats.blender import BLENDER, BlenderFrame, BlenderManifest, BlenderPool
from caustics.formats.render import RenderCamera
from caustics.formats.schema import FileName
from caustics.io import tiled_exr
from caustics.light import optics
from caustics.scenes import pool_draw, pool_scene
from caustics.scenes.albedo import load_albedo

INSTALL = "pip install 'caustics[blender]'"
MAX_FLOOR_SIDE = 8192     # pixels: a larger floor is exported at its first MIP level that fits


def load_bpy() -> ModuleType:
    """The ``bpy`` module; CausticsError (one line) if it is not installed, RunFailure if
    it is but cannot load.  Its start-up noise on the native streams is held back."""
    try:
        with deferred(), native_output_silenced():
            import bpy
    except ModuleNotFoundError as exc:
        if exc.name != "bpy":
            raise RunFailure(f"bpy cannot load, it lacks the module {exc.name}: reinstall "
                             f"it ({INSTALL})") from None
        raise CausticsError(f"bpy is not installed: {INSTALL}") from None
    except ImportError as exc:
        raise RunFailure(f"bpy cannot load ({exc}): install the system libraries it needs "
                         "(docs/blender.md) or reinstall it") from None
    return bpy


@contextmanager
def native_output_silenced() -> Iterator[None]:
    """Standard output and error, Python's and file descriptors 1 and 2, sent to
    /dev/null for the block: Blender prints its start-up (and a warning about numpy
    from a module caustics does not use), each save and each render's progress."""
    sys.stdout.flush()
    sys.stderr.flush()
    sink = os.open(os.devnull, os.O_WRONLY)
    saved = [os.dup(1), os.dup(2)]
    try:
        os.dup2(sink, 1)
        os.dup2(sink, 2)
        with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
            yield
    finally:
        for stream, copy in enumerate(saved, start=1):
            os.dup2(copy, stream)
            os.close(copy)
        os.close(sink)


def read_pool(folder: str | Path) -> BlenderPool:
    """The pool folder at ``folder``, checked to have what the scene needs: walls, a
    surface of at most :data:`caustics.exports.gltf.MAX_WATER_VERTICES` vertices and
    every frame of its loop; CausticsError (one line) otherwise."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CausticsError(f"pool folder {folder} not found: run caustics pool --out "
                            f"{folder} first, or point --pool at a pool folder")
    manifest, params = pool_format.read_scene_pool(folder, "a Blender export")
    missing = sorted(set(range(manifest.loop_frames)) - set(manifest.frames))
    if missing:
        raise CausticsError(f"pool {folder} lacks frame {missing[0]} of its "
                            f"{manifest.loop_frames}-frame loop, which a Blender scene plays: "
                            "make the pool again without --frames")
    cols, rows = manifest.surface_vertices
    if cols * rows > gltf.MAX_WATER_VERTICES:
        raise CausticsError(f"pool {folder}'s water surface has {cols}x{rows} vertices, more "
                            f"than the {gltf.MAX_WATER_VERTICES} a Blender export takes: "
                            "export a smaller pool (--size) or one baked with a lower "
                            "--tile-res")
    geometry = pool_scene.read_pool(folder).geometry
    view = pool_scene.preset_camera(geometry, "fig7", pool_scene.NO_CAMERA)
    return BlenderPool(folder, manifest, params,
                       RenderCamera(view.eye, view.target, view.fov_deg, "fig7"),
                       optics.sun_direction(params.sun_elevation, params.sun_azimuth),
                       surroundings(geometry))


SURROUNDINGS = {"coping": pool_draw.COPING_ALBEDO, "deck": pool_draw.DECK_ALBEDO,
                "lawn": pool_draw.LAWN_ALBEDO}


def surroundings(geometry: pool_draw.PoolGeometry
                 ) -> dict[str, tuple[tuple[float, float, float], np.ndarray]]:
    """The dry surfaces :func:`caustics.scenes.pool_draw.dry_surfaces` draws around the
    basin, by name: albedo and triangles (n, 3, 3), m.  The walls' dry faces, whose
    albedo is the tiles' image, are the walls' own objects."""
    dry = pool_draw.dry_surfaces(geometry).reshape(-1, 3, 9)
    return {name: (albedo, dry[np.all(np.isclose(dry[:, 0, 6:9], albedo), axis=1), :, :3])
            for name, albedo in SURROUNDINGS.items()}


def _floor_image(pool: BlenderPool, entry: pool_format.PoolFiles) -> np.ndarray:
    """A frame's floor irradiance (rows, cols, channels) at most MAX_FLOOR_SIDE a side."""
    image = pool_format.read_floor(pool.folder, pool.manifest, entry, MAX_FLOOR_SIDE)
    return image if image.ndim == 3 else image[..., None]


def write_frame(pool: BlenderPool, folder: Path, frame: int) -> BlenderFrame:
    """One frame's images, read from the pool (each checked against its manifest) and
    written into ``folder`` (:func:`caustics.formats.blender.write_frame`)."""
    entry = pool.manifest.frame(frame)
    return blender_format.write_frame(
        folder, frame, entry.time_s, _floor_image(pool, entry),
        pool_format.read_walls(pool.folder, pool.manifest, entry),
        pool_format.read_surface(pool.folder, pool.manifest, entry), pool.manifest.channels)


def write_albedo(pool: BlenderPool, folder: Path, albedo: Path | None
                 ) -> dict[str, FileName]:
    """The tile colour PNG of each box surface (the glTF export's: pool tiles, or the
    ``albedo`` image laid over the floor and repeated on the walls)."""
    frame = gltf.PoolFrame(pool.folder, pool.manifest, pool.manifest.files[0], pool.depth,
                           pool.params.viewing_ior, pool.params.viewing_absorption)
    return blender_format.write_albedo(
        folder, gltf.albedo_pngs(frame, load_albedo(albedo) if albedo is not None else None))


def export_blender(pool_dir: str | Path, out: str | Path, albedo: Path | None = None,
                   progress: ProgressFn | None = None, session: str = "fresh",
                   force: bool = False) -> BlenderManifest:
    """Export the pool folder ``pool_dir`` as ``out``/pool.blend and its image sequences,
    the tile colour from ``albedo`` (an image file) or pool tiles.  Everything is read
    and checked before ``out`` is touched; it is built beside ``out`` and switched in
    whole, manifest last.  ``session`` "fresh" empties bpy's data first (a
    command-line run); "keep" adds the scene to the file open in Blender (the add-on).
    Either way the scene stays in bpy's data, reading its images from ``out``.
    ``force`` moves what a user added to an earlier ``out`` aside.  Returns the
    manifest."""
    if session not in ("fresh", "keep"):
        raise ValueError(f"session {session!r} is not 'fresh' or 'keep'")
    bpy = load_bpy()
    with formats.reading(pool_dir):  # an input rebuilt meanwhile is refused
        pool = read_pool(pool_dir)
        if albedo is not None:
            load_albedo(albedo)  # a bad image is refused before --out is touched
        out = formats.check_out(out, blender_format.BLENDER, pool.folder, force=force)
        return _export(bpy, pool, out, albedo, progress, session, force)


def _export(bpy: ModuleType, pool: BlenderPool, out: Path, albedo: Path | None,
            progress: ProgressFn | None, session: str, force: bool) -> BlenderManifest:
    from caustics.exports import blender_scene  # imports bpy: only once it has loaded

    loop = pool.manifest.loop_frames
    steps = loop + 2
    with formats.building(out, blender_format.BLENDER, (pool.folder,),
                          force=force) as staging:
        albedo_names = write_albedo(pool, staging, albedo)
        frames = []
        for frame in range(loop):
            frames.append(write_frame(pool, staging, frame))
            if progress:
                progress(frame + 1, steps, "export blender")
        if session == "fresh":
            with native_output_silenced():
                bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = blender_scene.build_scene(pool, staging, frames[0], albedo_names)
        if progress:
            progress(loop + 1, steps, "export blender")
        with native_output_silenced():
            if session == "fresh":  # bpy holds this scene alone: a main file of it opens
                for other in [s for s in bpy.data.scenes if s != scene]:
                    bpy.data.scenes.remove(other)
                bpy.ops.wm.save_as_mainfile(
                    filepath=str((staging / blender_format.BLEND).resolve()), copy=True,
                    relative_remap=True, compress=True)
            else:  # Blender's open file holds the user's scenes too: the pool's alone
                bpy.data.libraries.write(str(staging / blender_format.BLEND), {scene},
                                         path_remap="RELATIVE_ALL", compress=True)
        pixels = pool.manifest.pixels
        floor = tiled_exr.level_sizes(*pixels)[tiled_exr.fitting_level(*pixels, MAX_FLOOR_SIDE)]
        manifest = BlenderManifest(
            pool=str(pool.folder.resolve()), blend=FileName(blender_format.BLEND),
            scene=scene.name, blender=bpy.app.version_string,
            objects=tuple(o.name for o in scene.objects), loop_frames=loop, fps=pool.fps,
            floor_pixels=floor, water_vertices=pool.manifest.surface_vertices,
            channels=pool.manifest.channels, sun_direction=pool.sun_direction,
            sun_strength=blender_scene.SUN_STRENGTH, camera=pool.camera, albedo=albedo_names,
            albedo_source=str(albedo) if albedo is not None else "pool tiles",
            files=tuple(frames))
        formats.write_typed(staging, BLENDER, manifest)
        built = staging
    blender_scene.rebase(built, out)  # the scene's images now lie in out
    if progress:
        progress(steps, steps, "export blender")
    return manifest
