"""Every PNG says what it holds (issue #32): OpenImageIO, a reader nobody here wrote,
labels the linear data PNGs (the tiles' atlases, the web page's textures) linear and
the pictures for people (floors, walls, box, renders, contact sheet) sRGB; and a
16-bit RGB image the tool reads (an albedo) keeps its 16 bits."""

from __future__ import annotations

import numpy as np
import pytest

from caustics.io.png import encode_png
from caustics.io.tiled_exr import load_oiio
from caustics.scenes.albedo import load_albedo

from .conftest import cli
from .test_hostile import BAKE

pytestmark = pytest.mark.slow  # six commands' folders: about 20 s

LINEAR, SRGB = "lin_rec709_scene", "srgb_rec709_scene"


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """A small bake, its pool, the tiles encodings with PNGs (unorm16, float) and the
    default compressed one, a render and a web page (of the compressed set)."""
    root = tmp_path_factory.mktemp("tags")
    steps = {"bake": ("bake", *BAKE),
             "pool": ("pool", "--bake", root / "bake", "--size", "2x2"),
             "export_tiles": ("export", "tiles", "--bake", root / "bake"),
             "tiles16": ("export", "tiles", "--bake", root / "bake", "--encoding", "unorm16"),
             "float": ("export", "tiles", "--bake", root / "bake", "--encoding", "float"),
             "render_pool": ("render", "pool", "--pool", root / "pool", "--size", "32x18",
                             "--frames", "0", "--no-video"),
             "export_web": ("export", "web", "--pool", root / "pool", "--tiles",
                            root / "export_tiles")}
    for name, step in steps.items():
        code, err = cli(*step, "--quiet", "--out", root / name)
        assert code == 0, err
    return root


def colour_space(path) -> str:
    oiio = load_oiio()
    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    try:
        return image.spec().getattribute("oiio:ColorSpace")
    finally:
        image.close()


@pytest.mark.parametrize("folder,pattern,expected", [
    ("tiles16", "atlas.*.png", LINEAR), ("float", "atlas.*.png", LINEAR),
    ("export_web", "*.png", LINEAR), ("pool", "floor.*.png", SRGB),
    ("pool", "wall_*.png", SRGB), ("pool", "box.png", SRGB), ("render_pool", "*.png", SRGB),
    ("bake", "contact_sheet.png", SRGB)])
def test_every_png_is_labelled_what_it_holds(folders, folder, pattern, expected):
    files = sorted((folders / folder).glob(pattern))
    assert files, f"no {pattern} in {folder}"
    assert {p.name: colour_space(p) for p in files} == {p.name: expected for p in files}


def test_a_16_bit_rgb_albedo_keeps_its_low_bytes(tmp_path):
    """Pillow reads a 16-bit RGB PNG as 8 bits: two albedos that differ only in their
    low bytes would load the same."""
    ramp = (np.arange(4 * 8 * 3, dtype=np.uint16).reshape(4, 8, 3) * 7 + 30000)
    paths = []
    for k, image in enumerate((ramp, ramp + 1)):
        paths.append(tmp_path / f"a{k}.png")
        paths[-1].write_bytes(encode_png(image, 16, colour="srgb"))
    a, b = (load_albedo(p) for p in paths)
    assert a.shape == (4, 8, 3) and np.all(b > a)
    # One 16-bit step near sRGB 0.46 is 1.3e-5 of linear albedo (an 8-bit one, 300 times).
    assert np.all(b - a < 3e-5)
