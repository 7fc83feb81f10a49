"""``caustics export tiles``: the baked tile set as per-frame atlases and tiles.json."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from benchmarks.fixtures import folder_bytes, small_params
from caustics import cli, formats
from caustics.core.errors import CausticsError
from caustics.exports.tiles import export_tiles
from caustics.formats import pool as pool_format
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import load_bake, map_name
from caustics.formats.tiles import TILES, TilesManifest
from caustics.io import exr
from caustics.light.optics import normals
from caustics.mapping.atlas import MAX_SIDE, layout
from caustics.model.params import BakeParams
from caustics.pool.make import PoolOptions, lay_cells, make_pool
from caustics.water.surface import SurfaceSynthesizer

FRAMES = 4


def small_shared(rgb: bool = False) -> BakeParams:
    """test_pool's small bake with 4 frames and the paper's 17 tiles (quick)."""
    params = small_params(rgb=rgb, frames=FRAMES)
    return replace(params, surface=replace(params.surface, corners="shared"))


@pytest.fixture(scope="module")
def baked(shared_bake) -> Path:
    return shared_bake(small_shared())


@pytest.fixture(scope="module")
def exported(baked, tmp_path_factory) -> tuple[Path, TilesManifest]:
    """The float export: the bake's values exactly."""
    out = tmp_path_factory.mktemp("tiles") / "tiles"
    return out, export_tiles(load_bake(baked), out, encoding="float")


@pytest.fixture(scope="module")
def encoded(baked, tmp_path_factory) -> tuple[Path, TilesManifest]:
    """The unorm16 export (the bake's own set, ``--budget full``)."""
    out = tmp_path_factory.mktemp("tiles") / "tiles"
    return out, export_tiles(load_bake(baked), out, budget="full")


def planes(path: Path, channels: list[str]) -> np.ndarray:
    read = exr.read_exr(path, expect=channels)[0]
    image = np.stack([read[c] for c in channels], -1)
    return image[..., 0] if len(channels) == 1 else image


def atlas(folder: Path, doc: TilesManifest, frame: int) -> np.ndarray:
    entry = next(e for e in doc.frames if e.frame == frame)
    return planes(folder / entry.atlas_exr, doc.channels)


def check_slots(folder: Path, doc: TilesManifest, source) -> None:
    """Every slot of every frame's EXR atlas is its map exactly; all else is zero."""
    for entry in doc.frames:
        image = atlas(folder, doc, entry.frame)
        assert image.shape[1::-1] == doc.atlas.size_px and image.dtype == np.float32
        covered = np.zeros(image.shape[:2], bool)
        for v in doc.variants:
            (x, y), (w, h) = v.slot_px, v.map_px
            expected = source.read(v.id, entry.frame)
            np.testing.assert_array_equal(image[y: y + h, x: x + w], expected)
            covered[y: y + h, x: x + w] = True
        assert not image[~covered].any(), "gutters and empty slots hold zeros"


def test_every_slot_is_its_map_exactly_and_the_gutters_are_zero(exported, baked):
    folder, doc = exported
    source = load_bake(baked)
    check_slots(folder, doc, source)
    grid, largest = doc.atlas, max(max(v.map_px) for v in doc.variants)
    assert grid.slot_px % 8 == 0 and grid.slot_px - largest >= grid.gutter_px >= 8
    assert [v.id for v in doc.variants] == list(source.params.tiles)
    assert grid.columns * grid.rows >= len(doc.variants) > grid.columns * (
        grid.rows - 1), "as many rows as needed, no more"
    assert abs(grid.columns - grid.rows) <= 1, "near-square"


def test_png_decodes_to_irradiance_with_one_scale_for_the_loop(exported, baked):
    folder, doc = exported
    source = load_bake(baked)
    scale = doc.atlas.png.scale
    assert scale == max(float(source.read(*key).max()) for key in source.records)
    brightest = []
    for entry in doc.frames:
        with Image.open(folder / entry.atlas_png) as image:
            assert image.mode == "I;16"
            values = np.asarray(image).astype(np.float64)
        linear = atlas(folder, doc, entry.frame)
        error = np.abs(values / 65535 * scale - linear).max()
        assert error <= scale / 65535 / 2 * (1 + 1e-9), entry
        brightest.append(values.max())
    assert max(brightest) == 65535 and min(brightest) < 65535, "one scale, not per frame"


def test_water_atlases_are_the_synthesizers_frames(exported, baked):
    folder, doc = exported
    source = load_bake(baked)
    synth = SurfaceSynthesizer(source.params.rendered_surface)
    side = doc.tile_res + 1
    assert doc.water.slot_px == side
    for v in doc.variants:
        spectrum, (x, y) = synth.spectrum(v.id), v.water_slot_px
        for entry in doc.frames:
            water = spectrum.frame(entry.frame)
            height = planes(folder / entry.height, ["height"])
            normal = planes(folder / entry.normal, ["X", "Y", "Z"])
            np.testing.assert_array_equal(height[y: y + side, x: x + side],
                                          water["height"].astype(np.float32))
            np.testing.assert_array_equal(normal[y: y + side, x: x + side],
                                          normals(water["grad_x"], water["grad_y"])
                                          .astype(np.float32))


def render_floor(folder: Path, doc: TilesManifest, cells: np.ndarray, frame: int,
                 reach: int) -> np.ndarray:
    """A renderer's floor, from the atlas and tiles.json alone: each cell gathers the
    map pixels of the cells within ``reach`` that land on it (overlap-add)."""
    image, res = atlas(folder, doc, frame).astype(np.float64), doc.tile_pixels
    variants = {v.id: v for v in doc.variants}
    rows, cols = cells.shape
    floor = np.zeros((rows * res, cols * res))
    for r, c in np.ndindex(rows, cols):
        for nr, nc in np.ndindex(2 * reach + 1, 2 * reach + 1):
            nr, nc = r + nr - reach, c + nc - reach
            if not (0 <= nr < rows and 0 <= nc < cols):
                continue  # beyond the floor: no cell, no light
            v = variants[int(cells[nr, nc])]
            (ox, oy), (w, h), (sx, sy) = v.offset_px, v.map_px, v.slot_px
            top, left = nr * res + oy, nc * res + ox           # the map's floor pixel
            y0, y1 = max(top, r * res), min(top + h, (r + 1) * res)
            x0, x1 = max(left, c * res), min(left + w, (c + 1) * res)
            if y0 < y1 and x0 < x1:
                floor[y0:y1, x0:x1] += image[sy + y0 - top: sy + y1 - top,
                                             sx + x0 - left: sx + x1 - left]
    return floor


def test_tiles_json_reproduces_the_composited_pool_floor(gl, exported, baked, tmp_path):
    folder, doc = exported
    source = load_bake(baked)
    options = PoolOptions(size=(3, 2), seed=2, walls=False, surface=False, preview=False)
    manifest = make_pool(gl, source, tmp_path / "pool", options)
    cells = lay_cells(options, source.variants)[1]
    assert tuple(map(tuple, cells.tolist())) == manifest.variants
    reach = doc.reach_cells
    assert reach >= 1, "the test bake's maps must reach into their neighbours"
    for frame in range(FRAMES):
        expected = exr.read_exr(tmp_path / "pool" / pool_format.floor_name(frame, "exr"))[0]
        actual = render_floor(folder, doc, cells, frame, reach)
        np.testing.assert_allclose(actual, expected["Y"], rtol=1e-6, atol=1e-12)
        own = render_floor(folder, doc, cells, frame, 0)
        assert np.abs(own - expected["Y"]).max() > 1e-3 * expected["Y"].max(), \
            "the neighbours' light matters"


def test_the_unorm16_atlas_is_the_maps_to_half_a_level_of_each_slots_scale(encoded, baked):
    """Each slot's map decodes (samples / 65535 x its frame's scale, the map's
    largest value) to within half a 16-bit level of that scale, and the whole
    atlas to 0.5 % relative L1 (the issue's bound; measured 0.003 % here, 0.012 %
    on the default bake): a scale of another slot or frame, or a map stored in
    another slot, is off by tens of %."""
    folder, doc = encoded
    source = load_bake(baked)
    assert doc.atlas.encoding == "unorm16" and doc.atlas.png is None
    assert doc.atlas.peak == max(float(source.read(*key).max()) for key in source.records)
    for entry in doc.frames:
        decoded = tiles_format.read_atlas(folder, doc, entry)[..., 0]
        total = error = 0.0
        for v in doc.variants:
            (x, y), (w, h) = v.slot_px, v.map_px
            expected = source.read(v.id, entry.frame).astype(np.float64)
            scale = entry.scales[v.id]
            assert scale == expected.max(initial=0) or (scale == 1 and not expected.any())
            diff = np.abs(decoded[y: y + h, x: x + w] - expected)
            # half a level, and float32 rounding of the decoded value
            assert diff.max() <= scale * (1 / 65535 / 2 + 2**-22), (v.id, entry.frame)
            total, error = total + expected.sum(), error + diff.sum()
        assert error / total <= 5e-3
        assert error > 0, "quantised, not a copy"


def test_the_unorm16_export_is_under_a_third_of_the_float_exports_bytes(encoded, exported):
    """The issue's bound, on the small bake, for the files that hold the bake (the
    shader, its ports, the examples and the table, 0.3 MB whatever the bake, weigh
    more than a small bake's maps; the default bake's numbers are
    benchmarks/export_tiles.py's)."""
    fixed = {*tiles_format.EXAMPLE_NAMES, *tiles_format.PORT_NAMES.values(),
             tiles_format.LIBRARY_NAME, tiles_format.TABLE_NAME}
    new, old = ({name: size for name, size in folder_bytes(folder).items() if name not in fixed}
                for folder in (encoded[0], exported[0]))
    assert sum(new.values()) <= sum(old.values()) / 3
    assert set(old) - set(new) == {"atlas.*.exr", "atlas.*.f16"}


def test_the_unorm16_water_is_the_float_exports_in_half_floats(encoded, exported):
    """Heights (m) to 2^-11 relative (4 um on the default bake's waves of +-1 cm) and
    normals to 2.4e-4: far below a texel of refraction's effect."""
    (folder, doc), (floats, _) = encoded, exported
    assert doc.water.pixels == "half"
    for entry in doc.frames:
        for name, channels in ((entry.height, ["height"]), (entry.normal, ["X", "Y", "Z"])):
            half = planes(folder / name, channels)
            np.testing.assert_array_equal(half, half.astype(np.float16))  # half floats
            np.testing.assert_allclose(half, planes(floats / name, channels), rtol=2**-11,
                                       atol=2**-24)


def test_a_swapped_atlas_is_refused(encoded, tmp_path):
    folder = tmp_path / "tiles"
    shutil.copytree(encoded[0], folder)
    shutil.copyfile(folder / "atlas.0001.png", folder / "atlas.0000.png")
    doc = formats.read_typed(folder, TILES)
    with pytest.raises(CausticsError, match="atlas.0000.png and its scales are not the atlas of "
                                            "frame 0"):
        tiles_format.read_atlas(folder, doc, doc.frames[0])


def test_an_export_is_deterministic_and_sized_by_the_bake_alone(exported, baked, tmp_path):
    folder, doc = exported
    again = tmp_path / "again"
    export_tiles(load_bake(baked), again, encoding="float")
    files = sorted(p.name for p in folder.iterdir())
    assert files == sorted(p.name for p in again.iterdir())
    assert all((folder / f).read_bytes() == (again / f).read_bytes() for f in files)
    # Every image is one of the two atlases, whose sizes follow from the bake alone
    # (17 variants: 5 x 4 slots of the largest map side + the gutter, rounded up to 8).
    slot = -(-(max(max(v.map_px) for v in doc.variants) + 8) // 8) * 8
    assert doc.atlas.size_px == (5 * slot, 4 * slot)
    assert doc.water.size_px == (5 * (doc.tile_res + 1), 4 * (doc.tile_res + 1))
    sizes = {doc.atlas.size_px, doc.water.size_px}
    for entry in doc.frames:
        for name in (entry.atlas_exr, entry.height, entry.normal):
            assert exr.read_header(folder / name)[0] in sizes, name
        with Image.open(folder / entry.atlas_png) as image:
            assert image.size == doc.atlas.size_px


def test_an_rgb_bake_exports_every_channel(shared_bake, tmp_path):
    source = load_bake(shared_bake(small_shared(rgb=True)))
    doc = export_tiles(source, tmp_path / "tiles", frames=[2], png_bits=8, encoding="float")
    assert doc.channels == ("R", "G", "B") and [e.frame for e in doc.frames] == [2]
    check_slots(tmp_path / "tiles", doc, source)
    with pytest.raises(CausticsError, match="holds one channel .Y., and this bake has R, G, B"):
        export_tiles(source, tmp_path / "compressed", frames=[2], budget="16MiB")
    rgb = export_tiles(source, tmp_path / "rgb", frames=[2])  # unorm16, as it holds RGB
    assert rgb.atlas.encoding == "unorm16"
    decoded = tiles_format.read_atlas(tmp_path / "rgb", rgb, rgb.frames[0])
    exact = atlas(tmp_path / "tiles", doc, 2)
    assert np.abs(decoded - exact).max() <= max(rgb.frames[0].scales) * (1 / 65535 / 2 + 2**-22)
    with Image.open(tmp_path / "tiles" / doc.frames[0].atlas_png) as image:
        assert image.mode == "RGB"
        values = np.asarray(image).astype(np.float64)
    scale = doc.atlas.png.scale
    error = np.abs(values / 255 * scale - atlas(tmp_path / "tiles", doc, 2)).max()
    assert error <= scale / 255 / 2 * (1 + 1e-9)


def test_an_atlas_larger_than_a_gpu_takes_is_refused():
    assert max(layout(73, 1800, "caustic", "fix").size) <= MAX_SIDE
    with pytest.raises(CausticsError, match="more than the 16384 pixels a side GPUs take: fix"):
        layout(73, 1824, "caustic", "fix")


# --- the command -------------------------------------------------------------------


def test_cli_exports_the_selected_frames(encoded, baked, tmp_path, capsys):
    folder, full = encoded
    out = tmp_path / "tiles"
    assert cli.main(["export", "tiles", "--bake", str(baked), "--out", str(out),
                     "--frames", "1,3", "--encoding", "unorm16", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    doc = formats.read_typed(out, TILES)
    assert [e.frame for e in doc.frames] == [1, 3]
    expected = set(doc.names())  # the frames' atlases, the table, library and examples
    assert {p.name for p in out.iterdir()} == expected | {"tiles.json", ".caustics-kind"}
    assert doc.frames[1].time_s == pytest.approx(3 * doc.loop_seconds / FRAMES)
    for name in expected:  # a selection writes the same bytes: one scale for the loop
        assert (out / name).read_bytes() == (folder / name).read_bytes(), name


def _damage(folder: Path) -> None:
    path = folder / map_name(3, 1)
    read, attrs = exr.read_exr(path)
    read["Y"][2, 2] += 0.25
    exr.write_exr(path, read, attributes=attrs)


@pytest.mark.parametrize("case,message", [
    ("missing", "not found"), ("out is the bake", "is the input folder"),
    ("out holds the bake", "holds the input folder"), ("frames", "the bake has 4 frames"),
    ("damaged", "is damaged"), ("png bits", "add --encoding float")])
def test_bad_input_is_one_line_and_writes_nothing(baked, tmp_path, capsys, case, message):
    source = tmp_path / "work" / "bake"
    shutil.copytree(baked, source)
    if case == "damaged":
        _damage(source)
    before = {p: p.read_bytes() for p in source.rglob("*") if p.is_file()}
    out = {"out is the bake": source, "out holds the bake": source.parent}.get(
        case, tmp_path / "tiles")
    args = ["export", "tiles", "--bake", str(tmp_path / "nowhere" if case == "missing"
                                             else source), "--out", str(out), "--quiet"]
    extra = {"frames": ["--frames", "2-4"], "png bits": ["--png-bits", "8"]}.get(case, [])
    assert cli.main(args + extra) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("caustics export tiles: error: ") and "\n" not in err, err
    assert message in err, err
    assert not (tmp_path / "tiles").exists()
    assert {p: p.read_bytes() for p in source.rglob("*") if p.is_file()} == before


def test_png_bits_16_is_what_unorm16_writes(encoded, baked, tmp_path):
    """``--png-bits 16`` is unorm16's own depth, so it is accepted (the same bytes);
    8 bits are the float form's alone."""
    assert cli.main(["export", "tiles", "--bake", str(baked), "--out", str(tmp_path / "t"),
                     "--encoding", "unorm16", "--png-bits", "16", "--quiet"]) == 0
    name = encoded[1].frames[0].atlas
    assert (tmp_path / "t" / name).read_bytes() == (encoded[0] / name).read_bytes()
    assert cli.main(["export", "tiles", "--bake", str(baked), "--out", str(tmp_path / "u"),
                     "--encoding", "unorm16", "--png-bits", "8", "--quiet"]) == 2
