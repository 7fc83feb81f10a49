"""Atomic writes, EXR and PNG export."""

import errno
import io
import json
import os
import stat
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import OpenEXR
import pytest
from PIL import Image

from caustics.core.errors import CausticsError, RunFailure
from caustics.core.shared import TONE_TOE_OFFSET
from caustics.io import atomic
from caustics.io.atomic import atomic_path, ensure_dir, write_json_atomic
from caustics.io.exr import read_exr, write_exr
from caustics.io.png import encode_png, write_png
from caustics.io.tone import (
    AUTO_LEVEL,
    auto_exposure,
    neutral,
    neutral_grey_inverse,
    to_png_array,
    tonemap,
)

from .conftest import cli


def maps(seed=0, shape=(17, 23)):
    rng = np.random.default_rng(seed)
    return {name: (rng.random(shape) * 50 - 5).astype(np.float32) for name in "RGB"}


def leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if ".tmp-" in p.name)


def fail_with(err: int):
    def replace(*_args):
        raise OSError(err, os.strerror(err))

    return replace


# --- atomic ------------------------------------------------------------------


def test_atomic_path_writes_a_hidden_sibling_then_renames(tmp_path):
    target = tmp_path / "map.bin"
    with atomic_path(target) as tmp:
        # Same folder (so the rename is atomic), hidden, and not the target itself.
        assert tmp.parent == tmp_path and tmp.name.startswith(".") and tmp != target
        tmp.write_bytes(b"new")
        assert not target.exists()
    assert target.read_bytes() == b"new"
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_atomic_path_cleans_up_and_keeps_old_file_on_exception(tmp_path, error):
    target = tmp_path / "map.bin"
    target.write_bytes(b"old")
    with pytest.raises(error):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise error("interrupted")
    assert target.read_bytes() == b"old"
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize(
    ("err", "words"),
    [(errno.ENOSPC, "disk full writing"), (errno.EDQUOT, "disk full writing"),
     (errno.EACCES, "choose a writable --out"), (errno.EROFS, "read-only file system")],
)  # fmt: skip
def test_failed_rename_is_a_clear_error_and_leaves_nothing(tmp_path, monkeypatch, err, words):
    target = tmp_path / "map.json"
    target.write_text("old")
    monkeypatch.setattr(atomic.os, "replace", fail_with(err))
    with pytest.raises(CausticsError, match=words) as info:
        write_json_atomic(target, {"a": 1})
    assert str(target) in str(info.value)
    assert target.read_text() == "old"
    assert leftovers(tmp_path) == []


def test_a_folder_that_cannot_take_the_temporary_is_one_clear_error(tmp_path, monkeypatch):
    """A read-only mount: creating the temporary fails, and so does removing it; the
    clean-up must not turn the clear error into a traceback."""
    def refuse(*_args, **_kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(atomic.Path, "open", refuse)
    monkeypatch.setattr(atomic.Path, "unlink", refuse)
    with pytest.raises(CausticsError, match="read-only file system"):
        write_json_atomic(tmp_path / "t.json", {"a": 1})


@pytest.mark.parametrize("read_only, reason", [(True, "read-only file system"),
                                               (False, "permission denied")])
def test_an_unwritable_out_names_its_cause(tmp_path, monkeypatch, read_only, reason):
    """A folder on a read-only mount is reported as such, not as a permission to fix."""
    class Stat:
        f_flag = os.ST_RDONLY if read_only else 0

    monkeypatch.setattr(atomic.os, "access", lambda *_args: False)
    monkeypatch.setattr(atomic.os, "statvfs", lambda _path: Stat())
    with pytest.raises(RunFailure, match=f"cannot write to .*: {reason}; choose a writable"):
        atomic.ensure_dir(tmp_path)


def test_a_path_through_a_file_is_one_clear_line(tmp_path):
    (tmp_path / "file").write_text("x")
    code, err = cli("tiling", "3x3", "--png", str(tmp_path / "file" / "x.png"))
    assert code == 2 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and "--out" in err
    assert (tmp_path / "file").read_text() == "x"


def test_a_truncated_exr_is_one_line_even_from_the_native_library(tmp_path):
    """OpenEXR's C core writes its own lines to file descriptor 2 (which capsys does not
    see) for a truncated file: a fresh process must print only the one error."""
    path = write_exr(tmp_path / "m.exr", maps(4, shape=(200, 200)))
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    code = ("import sys; from caustics.io.exr import read_exr; from caustics.core.errors import "
            f"CausticsError\ntry: read_exr({str(path)!r})\nexcept CausticsError as e: "
            "print(e, file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout == "", done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "is truncated or corrupt" in lines[0], done.stderr


def test_the_longest_legal_file_name_can_be_written(tmp_path):
    target = tmp_path / ("é" * 100 + "a" * 50 + ".json")  # 255 bytes in UTF-8
    assert len(os.fsencode(target.name)) == 255
    write_json_atomic(target, {"a": 1})
    assert json.loads(target.read_text()) == {"a": 1} and leftovers(tmp_path) == []


def test_a_link_is_followed_and_kept(tmp_path):
    (tmp_path / "real.json").write_text("old")
    (tmp_path / "link.json").symlink_to("real.json")
    write_json_atomic(tmp_path / "link.json", {"a": 1})
    assert (tmp_path / "link.json").is_symlink()
    assert json.loads((tmp_path / "real.json").read_text()) == {"a": 1}


def test_a_fifo_is_written_not_replaced(tmp_path):
    """A named pipe a program reads is written in place (its reader open first: one
    nobody reads is refused, tests/test_hostile.py)."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)   # a reader, open before the write
    try:
        write_json_atomic(fifo, {"a": 1})   # a few bytes: the pipe's buffer holds them
        os.set_blocking(reader, True)
        data = b""
        while chunk := os.read(reader, 4096):
            data += chunk
    finally:
        os.close(reader)
    assert json.loads(data) == {"a": 1}
    assert stat.S_ISFIFO(fifo.stat().st_mode) and leftovers(tmp_path) == []


def test_write_json_atomic_format(tmp_path):
    path = write_json_atomic(tmp_path / "m.json", {"b": [1, 2], "a": {"d": 1, "c": 2}})
    text = path.read_text()
    assert text == json.dumps({"a": {"c": 2, "d": 1}, "b": [1, 2]}, indent=2) + "\n"
    assert text.index('"a"') < text.index('"b"')


def test_ensure_dir_creates_nested_and_rejects_files(tmp_path):
    out = ensure_dir(tmp_path / "a" / "b")
    assert out.is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(CausticsError, match="is a file, not a directory"):
        ensure_dir(tmp_path / "file")
    with pytest.raises(CausticsError, match="is a file; choose another --out"):
        ensure_dir(tmp_path / "file" / "sub")


def test_ensure_dir_reports_unwritable(tmp_path, monkeypatch):
    # Tests may run as root, which ignores permission bits, so fake the check.
    monkeypatch.setattr(atomic.os, "access", lambda *_a: False)
    with pytest.raises(CausticsError, match="permission denied; choose a writable --out"):
        ensure_dir(tmp_path)


# --- EXR -----------------------------------------------------------------------


def test_exr_float32_round_trip_is_exact(tmp_path):
    data = maps()
    write_exr(tmp_path / "m.exr", data)
    channels, _ = read_exr(tmp_path / "m.exr", expect=("R", "G", "B"))
    assert sorted(channels) == ["B", "G", "R"]
    for name, array in data.items():
        assert channels[name].dtype == np.float32
        assert np.array_equal(channels[name], array)


def test_exr_is_scanline_zip_with_row_zero_first(tmp_path):
    ramp = np.repeat(np.arange(5, dtype=np.float32)[:, None], 3, axis=1)
    write_exr(tmp_path / "m.exr", {"Y": ramp})
    exr = OpenEXR.File(str(tmp_path / "m.exr"), separate_channels=True)
    header = exr.header()
    assert header["compression"] == OpenEXR.ZIP_COMPRESSION
    assert header["lineOrder"] == OpenEXR.INCREASING_Y
    assert np.array_equal(exr.channels()["Y"].pixels[:, 0], np.arange(5))


def test_exr_half_round_trip_within_half_precision(tmp_path):
    data = maps(1)
    write_exr(tmp_path / "h.exr", data, half=True)
    channels, _ = read_exr(tmp_path / "h.exr")
    for name, array in data.items():
        assert np.allclose(channels[name], array, rtol=2**-11, atol=2**-24)
        assert not np.array_equal(channels[name], array)  # really stored as half
    assert (tmp_path / "h.exr").stat().st_size < 0.75 * _size_float(tmp_path, data)


def _size_float(tmp_path, data):
    return write_exr(tmp_path / "f.exr", data).stat().st_size


def test_exr_half_refuses_values_beyond_half_range(tmp_path):
    with pytest.raises(CausticsError, match="exceeds 65504"):
        write_exr(tmp_path / "h.exr", {"Y": np.full((2, 2), 1e5)}, half=True)
    assert not (tmp_path / "h.exr").exists()


def test_exr_attributes_round_trip(tmp_path):
    attrs = {"caustics:tile": "A3", "caustics:frame": 7, "caustics:depth": 1.5, "caustics:t": 0.1}
    write_exr(tmp_path / "m.exr", maps(), attributes=attrs)
    _, got = read_exr(tmp_path / "m.exr")
    assert got["caustics:tile"] == "A3"
    assert got["caustics:frame"] == 7
    assert got["caustics:depth"] == 1.5
    assert got["caustics:t"] == pytest.approx(0.1, rel=1e-7)  # EXR float is 32-bit
    assert set(got) == set(attrs)


def test_exr_rejects_reserved_or_odd_attributes(tmp_path):
    with pytest.raises(ValueError, match="reserved"):
        write_exr(tmp_path / "m.exr", maps(), attributes={"compression": "none"})
    with pytest.raises(ValueError, match="str, int or float"):
        write_exr(tmp_path / "m.exr", maps(), attributes={"caustics:x": [1]})


def test_exr_bytes_are_deterministic(tmp_path):
    data = maps(2, shape=(300, 200))
    a = write_exr(tmp_path / "a.exr", data, attributes={"caustics:tile": "B"}).read_bytes()
    b = write_exr(tmp_path / "b.exr", data, attributes={"caustics:tile": "B"}).read_bytes()
    assert a == b


def test_exr_missing_file(tmp_path):
    with pytest.raises(CausticsError, match=r"nope\.exr not found"):
        read_exr(tmp_path / "nope.exr")


def test_exr_foreign_file(tmp_path):
    path = tmp_path / "picture.exr"
    write_png(path, np.zeros((4, 4), np.uint8), colour="srgb")
    with pytest.raises(CausticsError, match=r"picture\.exr is not an OpenEXR file"):
        read_exr(path)


@pytest.mark.parametrize("damage", ["truncate", "header", "scramble"])
def test_exr_truncated_or_corrupt(tmp_path, damage):
    # A smooth map, so ZIP really compresses it: EXR has no checksums, and damage
    # inside chunks stored raw (incompressible noise) is undetectable.
    ramp = np.add.outer(np.arange(64.0), np.arange(64.0)).astype(np.float32)
    path = write_exr(tmp_path / "bad.exr", {"R": ramp, "G": ramp * 2})
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "header":
        data = data[:40]
    else:
        middle = len(data) // 2
        data[middle : middle + 64] = b"\xff" * 64
    path.write_bytes(bytes(data))
    with pytest.raises(CausticsError, match=r"bad\.exr is truncated or corrupt") as info:
        read_exr(path)
    assert "\n" not in str(info.value)


def test_exr_missing_expected_channel(tmp_path):
    write_exr(tmp_path / "m.exr", {"Y": np.zeros((2, 2), np.float32)})
    with pytest.raises(CausticsError, match=r"m\.exr lacks channel\(s\) R, G"):
        read_exr(tmp_path / "m.exr", expect=("R", "G", "Y"))


def test_failed_exr_rewrite_keeps_the_earlier_good_file(tmp_path, monkeypatch):
    path = write_exr(tmp_path / "m.exr", maps(4))

    def disk_fills(self, data):
        with open(self, "wb") as f:
            f.write(data[: len(data) // 3])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", disk_fills)
    with pytest.raises(CausticsError, match=r"disk full writing .*m\.exr: free space"):
        write_exr(path, maps(5))
    monkeypatch.undo()
    channels, _ = read_exr(path)
    assert np.array_equal(channels["R"], maps(4)["R"])
    assert leftovers(tmp_path) == []


# --- PNG -----------------------------------------------------------------------


def png_chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """(kind, body) of every chunk of a PNG file, CRCs checked."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, []
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        assert struct.unpack(">I", data[pos + 8 + length : pos + 12 + length])[0] == zlib.crc32(
            kind + body
        )
        chunks.append((kind, body))
        pos += 12 + length
    return chunks


def decode_png(data: bytes):
    """Minimal PNG decoder for the encoder's output (filter types 0 and 2 only)."""
    chunks = png_chunks(data)
    width, height, bits, colour = struct.unpack(">IIBB", chunks[0][1][:10])
    raw = zlib.decompress(b"".join(body for kind, body in chunks if kind == b"IDAT"))
    rows = np.frombuffer(raw, np.uint8).reshape(height, -1)
    out, prior = [], np.zeros(rows.shape[1] - 1, np.uint8)
    for row in rows:
        assert row[0] in (0, 2)
        prior = row[1:] + (prior if row[0] == 2 else 0)
        out.append(prior)
    samples = np.array(out).view(">u2" if bits == 16 else np.uint8)
    return (
        samples.reshape(height, width, -1).squeeze(-1)
        if colour == 0
        else samples.reshape(height, width, 3)
    )


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("shape", [(9, 13), (9, 13, 3)])
def test_png_round_trip(tmp_path, bits, shape):
    rng = np.random.default_rng(bits)
    image = rng.integers(0, 2**bits, size=shape).astype(np.uint8 if bits == 8 else np.uint16)
    path = write_png(tmp_path / "p.png", image, bits, colour="linear")
    assert np.array_equal(decode_png(path.read_bytes()), image)
    with Image.open(path) as im:
        pil = np.array(im)
    assert pil.shape == shape
    # Pillow reads 16-bit RGB as 8-bit, keeping the high byte.
    expected = image >> 8 if (bits == 16 and len(shape) == 3) else image
    assert np.array_equal(pil.astype(np.int64), expected.astype(np.int64))


def test_png_holds_its_pixels_and_colour_and_is_written_atomically(tmp_path):
    """Deterministic bytes need a file of pixels and what they are alone: no time or
    text chunk that could differ between runs, and the same bytes in a fresh process."""
    image = np.arange(60, dtype=np.uint16).reshape(4, 5, 3) * 1000
    data = encode_png(image, 16, colour="linear")
    assert [kind for kind, _ in png_chunks(data)] == [b"IHDR", b"gAMA", b"cICP", b"IDAT",
                                                      b"IEND"]
    assert [kind for kind, _ in png_chunks(encode_png(image, 16, colour="srgb"))] == [
        b"IHDR", b"gAMA", b"sRGB", b"IDAT", b"IEND"]
    code = ("import sys, numpy as np; from caustics.io.png import encode_png; "
            "sys.stdout.buffer.write(encode_png(np.arange(60, dtype=np.uint16)"
            ".reshape(4, 5, 3) * 1000, 16, colour='linear'))")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, check=True)
    assert other.stdout == data
    write_png(tmp_path / "p.png", image, 16, colour="linear")
    assert leftovers(tmp_path) == []


def test_png_rejects_unquantised_or_odd_images():
    with pytest.raises(ValueError, match="uint8"):
        encode_png(np.zeros((2, 2)), 8, colour="srgb")
    with pytest.raises(ValueError, match=r"\(H, W\) or \(H, W, 3\)"):
        encode_png(np.zeros((2, 2, 4), np.uint8), 8, colour="srgb")
    with pytest.raises(ValueError, match="8 or 16"):
        encode_png(np.zeros((2, 2), np.uint8), 12, colour="srgb")
    with pytest.raises(ValueError, match="colour must be one of"):
        encode_png(np.zeros((2, 2), np.uint8), 8, colour="gamma 2.2")


def test_tonemap_is_monotonic_bounded_and_rolls_off_without_clipping():
    """The curve rises strictly over twelve decades and reaches 1 only at +inf: a
    highlight 100 times the white card is still below white (PBR Neutral's roll-off)."""
    linear = np.unique(np.concatenate([np.linspace(0, 3, 500), np.geomspace(3, 1e6, 500)]))
    out = tonemap(linear, exposure=1.0)
    assert out.min() >= 0 and out.max() < 1
    assert np.all(np.diff(out) > 0)
    assert out[0] == 0 and tonemap(np.array([np.inf]), 1.0)[0] == 1
    assert to_png_array(tonemap(np.array([10.0]), 1.0))[0] < 255


def test_tonemap_keeps_colours_below_the_knee_and_desaturates_highlights():
    """An albedo under the unit light keeps its hue: below TONE_START the curve only
    subtracts the toe's constant from every channel; far above it colours go white."""
    albedo = np.array([[[0.6, 0.35, 0.2]]])
    exposed = neutral(albedo)[0, 0]
    np.testing.assert_allclose(exposed, albedo[0, 0] - TONE_TOE_OFFSET, atol=1e-12)
    bright = neutral(albedo * 200)[0, 0]
    assert bright.max() - bright.min() < 0.25 * (albedo.max() - albedo.min())


def test_the_grey_inverse_undoes_the_curve():
    x = np.concatenate([np.linspace(0, 0.1, 50), np.geomspace(0.1, 1e4, 200)])
    back = neutral_grey_inverse(neutral(x[:, None])[:, 0])
    np.testing.assert_allclose(back, x, rtol=1e-9, atol=1e-12)


def test_tonemap_auto_exposure_puts_the_percentile_at_the_level():
    rng = np.random.default_rng(5)
    linear = rng.gamma(2.0, 0.5, size=(100, 100))
    level = np.percentile(linear, 99.5)
    assert auto_exposure(linear) == pytest.approx(AUTO_LEVEL / level)
    out = tonemap(linear)
    assert np.mean(out >= tonemap(np.array([level]), AUTO_LEVEL / level)[0]) \
        == pytest.approx(0.005, abs=0.001)
    assert 0.3 < np.median(out) < 0.9


def test_tonemap_handles_black_and_non_finite():
    assert np.all(tonemap(np.zeros((3, 3))) == 0)
    out = tonemap(np.array([np.nan, -1.0, np.inf, 1.0]))
    assert out.tolist()[:3] == [0.0, 0.0, 1.0]
    assert 0 < out[3] < 1


def test_to_png_array_quantises_to_nearest():
    values = np.array([0.0, 0.5, 1.0, 1.5, -0.2])
    assert to_png_array(values, 8).tolist() == [0, 128, 255, 255, 0]
    assert to_png_array(values, 16).dtype == np.uint16
    assert to_png_array(values, 16).tolist() == [0, 32768, 65535, 65535, 0]


def test_tonemapped_png_is_readable(tmp_path):
    image = to_png_array(tonemap(np.random.default_rng(6).random((8, 8, 3)) * 3), 16)
    with Image.open(io.BytesIO(encode_png(image, 16, colour="srgb"))) as im:
        assert im.size == (8, 8)
