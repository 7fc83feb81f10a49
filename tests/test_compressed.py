"""The compressed tile set (``export tiles``' default): KTX2 and DDS files of BC4
and EAC R11 blocks within a GPU-memory budget, read back by an independent
decoder, by ktx-parse and by the GPU (FloorMapper)."""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import texture2ddecoder

from benchmarks.fixtures import small_params
from caustics import formats
from caustics.core.errors import CausticsError
from caustics.exports import budget as budgets
from caustics.exports.tiles import _blur, export_tiles
from caustics.formats import blocks, dds, ktx2
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import load_bake
from caustics.formats.tiles import TILES
from caustics.formats.tiles_sets import CODEC_FILES
from caustics.mapping.atlas import placements
from caustics.mapping.lookup import FloorMapper
from tests.conftest import cli
from tests.test_containers import KTX_PARSE, needs_ktx_parse

FRAMES = 4
T2D = {"bc4": texture2ddecoder.decode_bc4, "eac_r11": texture2ddecoder.decode_eacr}


@pytest.fixture(scope="module")
def baked(shared_bake) -> Path:
    """17 tiles x 4 frames of small maps (test_export_tiles' bake)."""
    params = small_params(frames=FRAMES)
    return shared_bake(replace(params, surface=replace(params.surface, corners="shared")))


@pytest.fixture(scope="module")
def compressed(baked, tmp_path_factory):
    """The default export: the bake's resolution fits 64 MiB."""
    out = tmp_path_factory.mktemp("compressed") / "tiles"
    return out, export_tiles(load_bake(baked), out)


@pytest.fixture(scope="module")
def floats(baked, tmp_path_factory):
    out = tmp_path_factory.mktemp("floats") / "tiles"
    return out, export_tiles(load_bake(baked), out, encoding="float")


def _full_bytes(bake) -> int:
    return budgets.at_resolution(placements(bake), bake.params.map_res, bake.frames,
                                 bake.params.map_res).gpu_bytes


@pytest.fixture(scope="module")
def budgeted(baked, tmp_path_factory):
    """A budget of 40 % of the full set's atlas bytes: fewer pixels a tile."""
    bake = load_bake(baked)
    out = tmp_path_factory.mktemp("budgeted") / "tiles"
    side = budgets.side_bytes(len(bake.params.tiles), bake.frames)
    size = side + int(0.4 * (_full_bytes(bake) - side))
    return out, export_tiles(bake, out, budget=str(size)), size


def test_the_default_export_is_the_compressed_loop_within_64_mib(compressed, baked):
    folder, doc = compressed
    bake = load_bake(baked)
    assert doc.atlas.encoding == "compressed" and doc.atlas.transfer == "sqrt"
    assert doc.atlas.levels == budgets.LEVELS and doc.water is None
    assert doc.budget.asked_bytes == 64 * 2**20 and doc.budget.tile_pixels == bake.params.map_res
    assert {(s.codec, s.container) for s in doc.sets} == {("bc4", "ktx2"), ("eac_r11", "ktx2"),
                                                          ("bc4", "dds")}
    assert {p.name for p in folder.iterdir()} == set(doc.names()) | {"tiles.json",
                                                                      ".caustics-kind"}
    for s in doc.sets:  # the bytes counted are the blocks the file holds, and the side tables
        texture = tiles_format.read_set(folder, doc, s.codec, s.container)
        assert texture.layers == FRAMES
        held = sum(len(level) for level in texture.levels)
        assert s.gpu_bytes == doc.budget.gpu_bytes == held + budgets.side_bytes(17, FRAMES)


def test_an_export_is_deterministic(compressed, baked, tmp_path):
    folder, _ = compressed
    export_tiles(load_bake(baked), tmp_path / "again")
    for name in ("tiles.json", *CODEC_FILES.values()):
        assert (folder / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name


def _t2d_layer(texture, layer: int) -> np.ndarray:
    """texture2ddecoder's decode of level 0 of one layer, in [0, 1] (8-bit output)."""
    size = blocks.blocks_bytes(texture.width, texture.height)
    data = texture.levels[0][layer * size:(layer + 1) * size]
    w4, h4 = -(-texture.width // 4) * 4, -(-texture.height // 4) * 4
    bgra = np.frombuffer(T2D[texture.codec](data, w4, h4), np.uint8).reshape(h4, w4, 4)
    return bgra[:texture.height, :texture.width, 2] / 255.0


@pytest.mark.parametrize("codec", blocks.CODECS)
def test_an_independent_decoder_reads_the_bakes_maps_from_the_blocks(compressed, baked, codec):
    """texture2ddecoder (Perfare's, nobody's here) decodes each layer to the bake's
    maps: value^2 x the slot's scale within 4 % relative L1 after a 1-pixel blur
    (its output is 8-bit, which alone costs about 1 %; measured 1.6 % BC4, 1.9 %
    EAC on this bake), and our own decoder agrees with it to its 8-bit rounding.  A
    frame's layer in another's place, or a scale of another slot, is off by tens of
    %."""
    folder, doc = compressed
    bake = load_bake(baked)
    texture = tiles_format.read_set(folder, doc, codec)
    for layer, entry in enumerate(doc.frames):
        theirs = _t2d_layer(texture, layer)
        ours = tiles_format.tiles_sets.layer_values(texture, layer)
        assert np.abs(theirs - ours).max() <= 1 / 255 + 1e-9
        error = total = 0.0
        for v in doc.variants:
            (x, y), (w, h) = v.slot_px, v.map_px
            expected = bake.read(v.id, entry.frame).astype(np.float64)
            assert entry.scales[v.id] == pytest.approx(float(expected.max()), rel=1e-6)
            decoded = theirs[y:y + h, x:x + w] ** 2 * entry.scales[v.id]
            error += np.abs(_blur(decoded) - _blur(expected)).sum()
            total += _blur(expected).sum()
        assert error / total <= 0.04, (codec, layer, error / total)


def test_each_mip_level_is_the_mean_of_the_level_above(compressed):
    """Level k + 1 decodes to the 2x2 means of level k's irradiance, to the codec's
    error (10 % relative L1 after squaring, measured 7.1 % at level 1; a level of
    another layer, or a level not halved, is off by far more)."""
    folder, doc = compressed
    texture = tiles_format.read_set(folder, doc, "bc4")
    for level in range(1, doc.atlas.levels):
        above = tiles_format.tiles_sets.layer_values(texture, 1, level - 1) ** 2
        h, w = (s // 2 for s in above.shape)
        expected = above[:2 * h, :2 * w].reshape(h, 2, w, 2).mean(axis=(1, 3))
        got = tiles_format.tiles_sets.layer_values(texture, 1, level) ** 2
        assert np.abs(got - expected).sum() / expected.sum() <= 0.10, level


def test_the_dds_holds_the_ktx2s_bc4_blocks(compressed):
    folder, doc = compressed
    ktx = tiles_format.read_set(folder, doc, "bc4", "ktx2")
    assert dds.decode_dds((folder / "atlas.bc4.dds").read_bytes()) == ktx


@needs_ktx_parse
def test_ktx_parse_reads_the_exported_sets(compressed):
    """ktx-parse (npm, nobody's here) reads each file's header as tiles.json says."""
    folder, doc = compressed
    script = ("const {read} = require(process.argv[1]); const fs = require('fs');"
              "for (const p of process.argv.slice(2)) { const c = read(fs.readFileSync(p));"
              "console.log(JSON.stringify([c.vkFormat, c.pixelWidth, c.pixelHeight, c.layerCount,"
              "c.levels.length, c.supercompressionScheme,"
              "new TextDecoder().decode(c.keyValue['caustics.bake']).replace(/\\0$/, '')]));}")
    names = ["atlas.bc4.ktx2", "atlas.eac_r11.ktx2"]
    done = subprocess.run(["node", "-e", script, str(KTX_PARSE), *(str(folder / n)
                                                                  for n in names)],
                          capture_output=True, text=True, check=True, timeout=60)
    width, height = doc.atlas.size_px
    for line, vk in zip(done.stdout.splitlines(), (139, 153), strict=True):
        assert json.loads(line) == [vk, width, height, FRAMES, doc.atlas.levels, 2,
                                    doc.bake.params_hash]


def test_a_budget_keeps_the_largest_resolution_that_fits_and_all_the_light(budgeted, baked):
    """40 % of the full set's atlas bytes: the resolution one pixel finer would not fit;
    every map keeps its light (the means are the bake's to float32 rounding); the
    maps still cover their cells."""
    folder, doc, size = budgeted
    bake = load_bake(baked)
    map_res = bake.params.map_res
    assert doc.budget.gpu_bytes <= size and doc.budget.tile_pixels < map_res
    finer = budgets.at_resolution(placements(bake), map_res, FRAMES, doc.budget.tile_pixels + 1)
    assert finer.gpu_bytes > size
    assert doc.pixel_size == pytest.approx(doc.tile_size / doc.tile_pixels, rel=1e-12)
    for entry in doc.frames:
        for v in doc.variants:
            light = float(bake.read(v.id, entry.frame).astype(np.float64).sum()) / map_res**2
            assert entry.means[v.id][0] == pytest.approx(light, rel=1e-5, abs=1e-9)
            (ox, oy), (w, h) = v.offset_px, v.map_px
            assert ox <= 0 and oy <= 0 and ox + w >= doc.tile_pixels and oy + h >= doc.tile_pixels


@pytest.mark.parametrize("codec", blocks.CODECS)
def test_the_gpu_draws_the_compressed_set_as_the_float_set(gl, compressed, floats, codec):
    """FloorMapper uploads the blocks and mip levels as they are (llvmpipe decodes
    them): the exact lookup within 4 % relative L1 after a 1-pixel blur of the float
    set's (measured 1.8 % BC4, 2.0 % EAC), the filtered one within 7 % at 4 map
    pixels a screen pixel (measured 5.0 %, 4.1 %: level 2's few texels), its mean
    within 2 % (it decodes texels before filtering; filtering the
    roots darkened it by 2.6 % on the 45-degree bake, and edges more)."""
    images = {}
    for name, folder in (("ours", compressed[0]), ("float", floats[0])):
        mapper = FloorMapper(gl, folder, 5, codec=codec)
        try:
            images[name] = (mapper.render(0, 0, 3, 4, 0.3).astype(np.float64).squeeze(),
                            mapper.render(0, 0, 3, 4, 0.3, scale=4, filtered=True).squeeze())
        finally:
            mapper.release()
    (exact, filtered), (ref, ref_filtered) = images["ours"], images["float"]
    assert np.abs(_blur(exact) - _blur(ref)).sum() / _blur(ref).sum() <= 0.04
    assert np.abs(filtered - ref_filtered).sum() / ref_filtered.sum() <= 0.07
    assert filtered.mean() == pytest.approx(ref_filtered.mean(), rel=0.02)


@pytest.mark.parametrize("codec", blocks.CODECS)
def test_a_still_mapper_uploads_one_layer_of_blocks(gl, compressed, codec):
    """FloorMapper(still=True) on a compressed set (render pool's): one layer of
    blocks with its mip levels, rewritten in place when another frame is shown,
    drawing frame k as the whole loop's mapper does at frame k's time (exactly:
    the same blocks)."""
    still = FloorMapper(gl, compressed[0], 5, codec=codec, still=True)
    whole = FloorMapper(gl, compressed[0], 5, codec=codec)
    try:
        assert still.atlas.size[2] == 1
        loop = still.manifest.loop_seconds / still.manifest.loop_frames
        for frame in (3, 1):
            still.show(frame)
            for filtered, scale in ((False, 1), (True, 4)):
                ours = still.render(0, 0, 3, 4, 0.0, scale=scale, filtered=filtered)
                theirs = whole.render(0, 0, 3, 4, frame * loop, scale=scale,
                                      filtered=filtered)
                assert np.abs(ours - theirs).max() <= 1e-5 * theirs.mean()
    finally:
        still.release()
        whole.release()


def test_a_budgeted_floor_keeps_its_light_on_the_gpu(gl, budgeted, floats):
    """Fewer pixels a tile, the same light over a window of cells (1 %)."""
    means = []
    for folder in (budgeted[0], floats[0]):
        mapper = FloorMapper(gl, folder, 5)
        try:
            means.append(float(mapper.render(0, 0, 3, 4, 0.3).mean()))
        finally:
            mapper.release()
    assert means[0] == pytest.approx(means[1], rel=0.01)


# --- bad input -------------------------------------------------------------------------


@pytest.mark.parametrize("args,words", [
    (["--budget", "12 parsecs"], "is not a size: give one like 16MiB"),
    (["--budget", "0"], "is not a size of at least one byte"),
    (["--budget", "١٦MiB"], "is not a size"),
    (["--encoding", "float", "--budget", "16MiB"], "a budget sizes the compressed encoding"),
    (["--encoding", "unorm16", "--budget", "1GiB"], "a budget sizes the compressed encoding"),
    (["--encoding", "astc"], "invalid choice: 'astc'"),
    (["--budget", "10KiB"], "cannot hold the loop's 4 frames")])
def test_bad_budgets_are_one_line_and_write_nothing(baked, tmp_path, args, words):
    code, err = cli("export", "tiles", "--bake", baked, "--out", tmp_path / "tiles",
                    "--quiet", *args)
    assert code == 2 and words in err and err.count("\n") <= 1, err
    assert not (tmp_path / "tiles").exists()


def test_the_smallest_budget_named_is_one_that_works(baked, tmp_path):
    code, err = cli("export", "tiles", "--bake", baked, "--out", tmp_path / "tiles",
                    "--quiet", "--budget", "10KiB")
    named = err.split("give --budget ")[1].split(" ")[0]
    assert code == 2 and named.endswith("KiB")
    assert cli("export", "tiles", "--bake", baked, "--out", tmp_path / "tiles", "--quiet",
               "--budget", named) == (0, "")
    doc = formats.read_typed(tmp_path / "tiles", TILES)
    assert doc.budget.tile_pixels >= budgets.MIN_TILE_PIXELS
    assert doc.budget.gpu_bytes <= budgets.parse_budget(named)


def test_the_export_says_what_the_budget_chose(baked, tmp_path):
    code, err = cli("export", "tiles", "--bake", baked, "--out", tmp_path / "tiles")
    assert code == 0
    line = next(x for x in err.splitlines() if "predicted error" in x)
    assert "64.0 MiB: " in line and "pixels a tile" in line and "bc4 " in line, line


def _copy(compressed, tmp_path) -> Path:
    folder = tmp_path / "tiles"
    shutil.copytree(compressed[0], folder)
    return folder


@pytest.mark.parametrize("damage,words", [
    ("truncate", "checksum differs"), ("swap", "checksum differs"),
    ("scale", "checksum differs"), ("layers", "tiles.json gives"),
    ("missing", "is missing, though its manifest lists it")])
def test_a_damaged_set_is_refused_in_one_line(gl, compressed, tmp_path, damage, words):
    folder = _copy(compressed, tmp_path)
    path = folder / "atlas.bc4.ktx2"
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:-100])
    elif damage == "swap":
        shutil.copyfile(folder / "atlas.eac_r11.ktx2", path)
    elif damage == "missing":
        path.unlink()
    else:
        doc = json.loads((folder / "tiles.json").read_text())
        if damage == "scale":
            doc["frames"][1]["scales"][2] *= 2
        else:  # a valid file of one layer fewer, its checksum made to match
            texture, _ = ktx2.decode_ktx2(path.read_bytes())
            fewer = tuple(level[:len(level) // texture.layers * (texture.layers - 1)]
                          for level in texture.levels)
            data = ktx2.encode_ktx2(replace(texture, layers=texture.layers - 1, levels=fewer),
                                    {})
            path.write_bytes(data)
            scales = tuple(s for f in sorted(doc["frames"], key=lambda f: f["frame"])
                           for s in f["scales"])
            for s in doc["sets"]:
                if s["file"] == path.name:
                    s["checksum"] = tiles_format.file_checksum(data, scales)
        (folder / "tiles.json").write_text(json.dumps(doc))
    with pytest.raises(CausticsError) as caught:
        FloorMapper(gl, folder, 5)
    assert words in str(caught.value) and "\n" not in str(caught.value), caught.value


@pytest.mark.parametrize("codec", blocks.CODECS)
def test_the_predicted_error_is_frame_0s_decoded_error(compressed, baked, codec):
    """tiles.json's predicted error is what it says: frame 0's decoded maps against
    the bake's, relative L1 after the 1-pixel blur (here at the bake's resolution)."""
    folder, doc = compressed
    bake = load_bake(baked)
    texture = tiles_format.read_set(folder, doc, codec)
    first = min(doc.frames, key=lambda f: f.frame)
    values = tiles_format.tiles_sets.layer_values(texture, 0)
    error = total = 0.0
    for v in doc.variants:
        (x, y), (w, h) = v.slot_px, v.map_px
        ref = _blur(bake.read(v.id, first.frame).astype(np.float64))
        error += np.abs(_blur(values[y:y + h, x:x + w] ** 2 * first.scales[v.id]) - ref).sum()
        total += ref.sum()
    assert doc.budget.predicted_rel_l1[codec] == pytest.approx(error / total, rel=1e-6)
    assert 0 < error / total < 0.04


@pytest.mark.parametrize("damage", ["truncate", "garble", "ktx2 bytes"])
def test_a_damaged_dds_is_refused_in_one_line(compressed, tmp_path, damage):
    folder = _copy(compressed, tmp_path)
    path = folder / "atlas.bc4.dds"
    data = path.read_bytes()
    doc = formats.read_typed(folder, TILES)
    scales = [f.scales for f in sorted(doc.frames, key=lambda f: f.frame)]
    new = {"truncate": data[:-8], "garble": data[:4] + b"\xff" * 40 + data[44:],
           "ktx2 bytes": (folder / "atlas.bc4.ktx2").read_bytes()}[damage]
    path.write_bytes(new)
    doc = replace(doc, sets=tuple(  # the checksum made to match: the reader itself refuses
        replace(s, checksum=tiles_format.file_checksum(new, tuple(x for f in scales for x in f)))
        if s.file == path.name else s for s in doc.sets))
    with pytest.raises(CausticsError) as caught:
        tiles_format.read_set(folder, doc, "bc4", "dds")
    assert "is not a caustics DDS file" in str(caught.value), caught.value
    assert "\n" not in str(caught.value)
