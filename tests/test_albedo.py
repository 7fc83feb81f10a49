"""``--albedo IMAGE`` (caustics/scenes/albedo.py): hostile and odd files are refused
from their header, before any pixel is decoded, each in one line naming the file;
good files decode as before.  Also the shared input check
``caustics.core.limits.regular_file``.

The hostile files are built here: PNG headers forged with a valid CRC, EXRs through
caustics.io.exr (one with its data window forged), a FIFO.
"""

from __future__ import annotations

import os
import stat
import struct
import threading
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from caustics import cli
from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.io import exr
from caustics.scenes import albedo
from caustics.scenes.albedo import load_albedo, srgb_to_linear


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def forged_png(path: Path, width: int, height: int) -> Path:
    """A PNG whose IHDR (valid CRC) claims ``width`` x ``height`` 8-bit RGB pixels,
    with an empty image stream: a few dozen bytes."""
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header)
                     + _chunk(b"IDAT", zlib.compress(b"")) + _chunk(b"IEND", b""))
    return path


def forged_exr(path: Path, width: int, height: int) -> Path:
    """A valid 8 x 8 RGB EXR whose data window is then rewritten to claim
    ``width`` x ``height`` pixels."""
    exr.write_exr(path, {c: np.full((8, 8), 0.5, np.float32) for c in "RGB"})
    data = path.read_bytes()
    at = data.index(b"dataWindow\0box2i\0") + len(b"dataWindow\0box2i\0") + 4  # after size
    path.write_bytes(data[:at] + struct.pack("<4i", 0, 0, width - 1, height - 1)
                     + data[at + 16:])
    return path


def refused(path: Path) -> str:
    """The message load_albedo refuses ``path`` with: one line, exit 2, naming it."""
    with pytest.raises(CausticsError) as error:
        load_albedo(path)
    message = str(error.value)
    assert error.value.exit_code == 2
    assert "\n" not in message and str(path) in message, message
    return message


# --- sizes: refused from the header ---------------------------------------------------


def test_a_decompression_bomb_png_is_one_line(tmp_path):
    """A 65-byte PNG claiming 10^6 x 10^6 pixels (Pillow's DecompressionBombError)."""
    bomb = forged_png(tmp_path / "bomb.png", 10**6, 10**6)
    assert bomb.stat().st_size < 100
    assert "scale it down to at most" in refused(bomb)


def test_a_png_over_the_memory_budget_is_refused_before_decoding(tmp_path):
    """12000 x 12000 (under Pillow's bomb limit, over its warning): refused by the
    memory estimate, with no DecompressionBombWarning printed."""
    big = forged_png(tmp_path / "big.png", 12000, 12000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        message = refused(big)
    assert "12000 x 12000 pixels" in message and "of memory" in message
    assert f"{albedo.MAX_SQUARE_SIDE} x {albedo.MAX_SQUARE_SIDE}" in message
    assert 12000**2 * albedo.BYTES_PER_PIXEL > limits.MEMORY_BUDGET


def test_a_side_over_the_texture_limit_is_refused(tmp_path):
    wide = forged_png(tmp_path / "wide.png", limits.IMAGE_MAX_SIDE + 1, 4)
    assert f"more than the {limits.IMAGE_MAX_SIDE} a side" in refused(wide)


def test_the_largest_square_the_budget_takes_passes_the_size_checks(tmp_path):
    """The fix the messages give is itself accepted (refused only later, as a PNG
    without pixels)."""
    side = albedo.MAX_SQUARE_SIDE
    albedo._check_size(tmp_path / "x.png", side, side)
    with pytest.raises(CausticsError, match="of memory"):
        albedo._check_size(tmp_path / "x.png", side + 1, side + 1)


@pytest.mark.parametrize("size,words", [
    ((limits.IMAGE_MAX_SIDE + 1, 64), "a side"),
    # OpenImageIO refuses to open these itself (over its limits:imagesize_MB, or far
    # more pixels than a file of 377 bytes can hold): still one line.
    ((11000, 11000), "cannot be read as OpenEXR"),
    ((10**6, 10**6), "cannot be read as OpenEXR"),
])
def test_an_exr_claiming_a_huge_image_is_refused_from_its_header(tmp_path, size, words):
    assert words in refused(forged_exr(tmp_path / "big.exr", *size))


def test_an_exr_over_the_memory_budget_is_refused_before_decoding(tmp_path, monkeypatch):
    """The estimate counts the file's bytes and every channel's decoding; with the
    budget just under it, the 6 x 10 RGBA half EXR is refused and never decoded."""
    path = _exr(tmp_path / "e.exr", dict.fromkeys("RGBA", 0.5), half=True)
    decoding = path.stat().st_size + 60 * (6 * 4 + 12)
    monkeypatch.setattr(limits, "MEMORY_BUDGET", decoding - 1)

    class Decoded(Exception):
        pass

    def decode(*args: object) -> None:
        raise Decoded

    monkeypatch.setattr(albedo, "read_exr", decode)
    assert "(10 x 6 pixels) needs about" in refused(path)
    monkeypatch.setattr(limits, "MEMORY_BUDGET", decoding)
    with pytest.raises(Decoded):  # at the budget it passes the check and is decoded
        load_albedo(path)


# --- channels and values ----------------------------------------------------------------


def _exr(path: Path, planes: dict[str, float | np.ndarray], half: bool = False) -> Path:
    exr.write_exr(path, {name: np.broadcast_to(np.float32(v), (6, 10)).copy()
                         if np.ndim(v) == 0 else v for name, v in planes.items()}, half=half)
    return path


@pytest.mark.parametrize("channels", [("R", "G"), ("R", "A"), ("X", "Y", "Z"), ("A",),
                                      ("R", "G", "B", "Z")])
def test_an_exr_without_grey_or_rgb_is_one_line(tmp_path, channels):
    path = _exr(tmp_path / "odd.exr", dict.fromkeys(channels, 0.5))
    assert f"has channels {', '.join(sorted(channels))}" in refused(path)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_nan_or_infinity_in_an_exr_is_refused_where_it_is(tmp_path, value):
    green = np.full((6, 10), 0.5, np.float32)
    green[3, 7] = green[4, 1] = value
    path = _exr(tmp_path / "bad.exr", {"R": 0.5, "G": green, "B": 0.5}, half=True)
    message = refused(path)
    assert "channel G has 2 NaN or infinite pixels (the first at row 3, column 7)" in message


def test_exr_values_are_clamped_to_0_1_and_alpha_ignored(tmp_path):
    """Rounding past 0 or 1 (within ALBEDO_SLACK) is clamped; further is refused
    (tests/test_hostile.py)."""
    red = np.linspace(-0.0005, 1.0005, 60, dtype=np.float32).reshape(6, 10)
    image = load_albedo(_exr(tmp_path / "rgba.exr", {"R": red, "G": 0.25, "B": 1.0, "A": 0.0}))
    assert image.shape == (6, 10, 3) and image.dtype == np.float32
    np.testing.assert_array_equal(image[..., 0], np.clip(red, 0, 1))
    assert (image[..., 1] == 0.25).all() and (image[..., 2] == 1.0).all()


@pytest.mark.parametrize("channels", [("Y",), ("Y", "A"), ("L",)])
def test_a_grey_exr_is_copied_to_r_g_b(tmp_path, channels):
    grey = np.linspace(0, 1, 60, dtype=np.float32).reshape(6, 10)
    image = load_albedo(_exr(tmp_path / "grey.exr", {channels[0]: grey,
                                                     **dict.fromkeys(channels[1:], 1.0)}))
    assert image.flags.c_contiguous
    for k in range(3):
        np.testing.assert_array_equal(image[..., k], grey)


def test_a_png_named_exr_is_one_line(tmp_path):
    Image.new("RGB", (4, 4)).save(tmp_path / "picture.exr", format="PNG")
    assert "is not an OpenEXR file" in refused(tmp_path / "picture.exr")


# --- pictures (Pillow) ------------------------------------------------------------------


def _codes(shape: tuple[int, ...], top: int = 255) -> np.ndarray:
    return (np.arange(np.prod(shape)) * 37 % (top + 1)).reshape(shape)


def test_an_8_bit_rgb_png_is_srgb_decoded(tmp_path):
    """The table lookup gives the float64 formula's values rounded to float32."""
    codes = _codes((5, 7, 3)).astype(np.uint8)
    Image.fromarray(codes).save(tmp_path / "rgb.png")
    want = srgb_to_linear(codes / 255.0).astype(np.float32)
    np.testing.assert_array_equal(load_albedo(tmp_path / "rgb.png"), want)


@pytest.mark.parametrize("mode", ["L", "LA", "RGBA", "P", "1"])
def test_grey_palette_and_alpha_pngs_decode_with_alpha_ignored(tmp_path, mode):
    codes = _codes((5, 7, 3)).astype(np.uint8)
    picture = Image.fromarray(codes)
    if mode == "RGBA":
        picture.putalpha(0)  # transparent: the colour is still the albedo
    else:
        picture = picture.convert(mode)
    picture.save(tmp_path / "p.png")
    expected = np.asarray(picture.convert("RGB"), np.float64) / 255.0
    np.testing.assert_allclose(load_albedo(tmp_path / "p.png"), srgb_to_linear(expected),
                               rtol=1e-6)


def test_a_16_bit_grey_png_keeps_its_16_bits(tmp_path):
    codes = _codes((4, 6), 65535).astype(np.uint16)
    Image.fromarray(codes).save(tmp_path / "g16.png")
    image = load_albedo(tmp_path / "g16.png")
    want = srgb_to_linear(codes / 65535.0).astype(np.float32)
    for k in range(3):
        np.testing.assert_array_equal(image[..., k], want)


def test_a_float_tiff_is_refused_by_its_mode(tmp_path):
    Image.fromarray(np.full((4, 4), 0.5, np.float32)).save(tmp_path / "f.tif")
    assert "'F'" in refused(tmp_path / "f.tif")


@pytest.mark.parametrize("content", [b"not an image", b""])
def test_a_file_that_is_no_image_is_one_line(tmp_path, content):
    (tmp_path / "x.png").write_bytes(content)
    assert "cannot be read" in refused(tmp_path / "x.png")


def test_a_truncated_png_is_one_line(tmp_path):
    Image.fromarray(_codes((64, 64, 3)).astype(np.uint8)).save(tmp_path / "t.png")
    data = (tmp_path / "t.png").read_bytes()
    (tmp_path / "t.png").write_bytes(data[: len(data) // 2])
    assert "cannot be read" in refused(tmp_path / "t.png")


# --- not a regular file -----------------------------------------------------------------


def test_a_fifo_is_refused_without_blocking(tmp_path):
    """Opening a FIFO with no writer blocks forever: the check must not open it.  Run
    in a thread, so that a regression fails the test instead of hanging it."""
    fifo = tmp_path / "albedo.png"
    os.mkfifo(fifo)
    outcome: list[BaseException] = []
    worker = threading.Thread(target=lambda: outcome.append(
        pytest.raises(CausticsError, load_albedo, fifo).value), daemon=True)
    worker.start()
    worker.join(timeout=20)
    if worker.is_alive():  # blocked in open(): give it a writer so the thread ends
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        pytest.fail("load_albedo blocked on a FIFO")
    assert "is a named pipe (FIFO)" in str(outcome[0]) and str(fifo) in str(outcome[0])


@pytest.mark.parametrize("case,words", [
    ("missing", "does not exist"), ("directory", "is a directory"),
    ("device", "is a device"), ("broken link", "does not exist"),
    ("through a file", "Not a directory"),
])
def test_regular_file_refuses_what_is_no_file_in_one_line(tmp_path, case, words):
    (tmp_path / "file").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "gone")
    path = {"missing": tmp_path / "nowhere.png", "directory": tmp_path,
            "device": Path(os.devnull), "broken link": tmp_path / "dangling",
            "through a file": tmp_path / "file" / "x.png"}[case]
    with pytest.raises(CausticsError) as error:
        limits.regular_file(path, "albedo image")
    message = str(error.value)
    assert error.value.exit_code == 2 and "\n" not in message
    assert message.startswith(f"albedo image {path} cannot be read: ") and words in message


def test_regular_file_takes_a_file_and_a_link_to_one(tmp_path):
    (tmp_path / "a.png").write_bytes(b"x")
    (tmp_path / "link.png").symlink_to(tmp_path / "a.png")
    assert limits.regular_file(str(tmp_path / "a.png"), "image") == tmp_path / "a.png"
    assert limits.regular_file(tmp_path / "link.png", "image") == tmp_path / "link.png"


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_regular_file_refuses_an_unreadable_file(tmp_path):
    secret = tmp_path / "secret.png"
    secret.write_bytes(b"x")
    secret.chmod(stat.S_IWUSR)
    with pytest.raises(CausticsError, match="permission denied"):
        limits.regular_file(secret, "albedo image")


# --- the command line ------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_pool(gl, tmp_path_factory) -> Path:
    from tests.test_render_pool import make_test_pool

    return make_test_pool(gl, tmp_path_factory.mktemp("albedo"), 1e-6, frames=3)


@pytest.mark.slow
@pytest.mark.parametrize("case,words", [
    ("bomb", "claims more than"), ("red and green", "has channels G, R"),
    ("nan", "NaN or infinite"), ("fifo", "named pipe"),
])
def test_render_pool_refuses_a_hostile_albedo_in_one_line(small_pool, tmp_path, capsys,
                                                          case, words):
    """``caustics render pool --albedo``: exit 2, one line, no --out folder."""
    if case == "bomb":
        image = forged_png(tmp_path / "bomb.png", 10**6, 10**6)
    elif case == "fifo":
        image = tmp_path / "fifo.png"
        os.mkfifo(image)
    else:
        image = _exr(tmp_path / "a.exr", {"R": 0.5, "G": np.nan if case == "nan" else 0.5,
                                          **({"B": 0.5} if case == "nan" else {})})
    out = tmp_path / "render"
    status = cli.main(["render", "pool", "--quiet", "--pool", str(small_pool), "--out",
                       str(out), "--albedo", str(image), "--size", "32x18", "--no-video"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("caustics render pool: error: albedo image ") and words in err, err
    assert not out.exists()
