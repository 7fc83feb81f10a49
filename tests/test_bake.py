"""`caustics bake`: maps, manifest, energy, CPU reference, golden images, robustness."""

from __future__ import annotations

import contextlib
import io
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import OpenEXR
import pytest

from caustics import formats
from caustics.bake.run import bake
from caustics.cli import main
from caustics.core.errors import CausticsError
from caustics.formats.bake import read_map
from caustics.io import exr
from caustics.io.atomic import staging_path
from caustics.model.params import BakeParams
from caustics.model.reference import reference_map
from caustics.water.surface import SurfaceSynthesizer

from .conftest import run_caustics
from .golden import GOLDEN_MAPS, SMALL_BAKE, SMALL_SHARED, compare, golden_path

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def small(gl, tmp_path_factory):
    out = tmp_path_factory.mktemp("bake")
    return out, bake(gl, SMALL_BAKE, out)


def _record(manifest, tile, frame):
    return next(r for r in manifest.maps if (r.variant, r.frame) == (tile, frame))


def test_every_tile_and_frame_is_written(small):
    out, manifest = small
    frames = SMALL_BAKE.surface.frames
    assert len(manifest.maps) == len(SMALL_BAKE.tiles) * frames
    for rec in manifest.maps:
        image = read_map(out, rec, ("Y",))
        assert image.shape == (rec.pixels[1], rec.pixels[0])
        cols = SMALL_BAKE.map_res + 2 * rec.margin_px
        assert rec.pixels == (cols, cols)
        x0, y0, x1, y1 = rec.rect
        assert x1 - x0 == pytest.approx(cols * SMALL_BAKE.pixel_size)
        assert x0 < 0 and y0 < 0 and x1 > 1 and y1 > 1, "maps are larger than their tile"
    assert (out / "contact_sheet.png").read_bytes()[:4] == b"\x89PNG"
    leftovers = [p for p in out.rglob("*") if ".tmp-" in p.name]
    assert leftovers == []


def test_map_energy_equals_flux_entering_its_tile(small):
    out, manifest = small
    synth = SurfaceSynthesizer(SMALL_BAKE.surface)
    for tile in (0, 7, 16):
        surf = synth.tile(tile)
        for frame in range(SMALL_BAKE.surface.frames):
            rec = _record(manifest, tile, frame)
            ref = reference_map(surf["height"][frame], surf["grad_x"][frame],
                                surf["grad_y"][frame], (0, 0, 1, 1), rec.rect,
                                tuple(rec.pixels[::-1]), depth=SMALL_BAKE.depth)
            energy = read_map(out, rec, ("Y",)).sum(dtype=np.float64) * SMALL_BAKE.pixel_size**2
            assert energy == pytest.approx(ref.flux_in, rel=5e-3)   # the issue's +-0.5 %
            assert rec.flux == pytest.approx(energy, rel=1e-6)


def test_gl_map_matches_cpu_reference(small):
    out, manifest = small
    surf = SurfaceSynthesizer(SMALL_BAKE.surface).tile(9)
    for frame in (0, 3):
        rec = _record(manifest, 9, frame)
        ref = reference_map(surf["height"][frame], surf["grad_x"][frame], surf["grad_y"][frame],
                            (0, 0, 1, 1), rec.rect, tuple(rec.pixels[::-1]),
                            depth=SMALL_BAKE.depth)
        gpu = read_map(out, rec, ("Y",))
        rel_l1 = np.abs(gpu - ref.irradiance).sum() / ref.irradiance.sum()
        assert rel_l1 <= 0.02, rel_l1                 # the bound
        assert rel_l1 <= 1e-4, "same model, exact coverage: only float32 rounding differs"


@pytest.fixture(scope="module")
def small_shared(gl, tmp_path_factory):
    out = tmp_path_factory.mktemp("shared")
    return out, bake(gl, SMALL_SHARED, out)


@pytest.mark.parametrize("key", GOLDEN_MAPS, ids=lambda k: "-".join(map(str, k)))
def test_golden_maps(small, small_shared, key):
    """Guards the whole chain (noise, kernel, optics, coverage) against unintended
    change; the tolerance admits float32 rounding of another GL driver or BLAS."""
    out, manifest = small if key[0] == "star" else small_shared
    compare(read_map(out, _record(manifest, *key[1:]), ("Y",)), golden_path(*key),
            rel_l1=1e-4, rel_max=1e-3)


def test_golden_comparison_reports_images(tmp_path):
    golden = golden_path(*GOLDEN_MAPS[0])
    planes, _ = exr.read_exr(golden)
    with pytest.raises(AssertionError, match=r"actual\.exr.*expected\.exr.*diff\.exr") as err:
        compare(planes["Y"] * 1.01, golden, rel_l1=1e-4, rel_max=1e-3)
    for path in str(err.value).split("images: ")[1].split(", "):
        assert Path(path).is_file()


def test_same_seed_gives_identical_files(gl, small, tmp_path):
    out, manifest = small
    again = bake(gl, SMALL_BAKE, tmp_path)
    assert again == manifest
    for rec in manifest.maps[::7]:
        assert (tmp_path / rec.file).read_bytes() == (out / rec.file).read_bytes()
    other = bake(gl, replace(SMALL_BAKE, surface=replace(SMALL_BAKE.surface, seed=12)),
                 tmp_path / "other")
    assert read_map(tmp_path / "other", other.maps[0], ("Y",)).tobytes() != \
        read_map(out, manifest.maps[0], ("Y",)).tobytes()


def test_interrupted_bake_leaves_no_partial_file_and_resumes(gl, small, tmp_path, monkeypatch):
    out, manifest = small
    real_write, calls = exr.write_exr, []

    def flaky(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 20:
            raise KeyboardInterrupt
        return real_write(path, *args, **kwargs)

    target = tmp_path / "b"
    monkeypatch.setattr(exr, "write_exr", flaky)
    with pytest.raises(KeyboardInterrupt):
        bake(gl, SMALL_BAKE, target)
    monkeypatch.setattr(exr, "write_exr", real_write)
    partial = staging_path(target)
    written = sorted((partial / "maps").iterdir())
    assert len(written) == 19 and not target.exists(), "nothing appears until complete"
    assert all(".tmp-" not in p.name for p in written)
    stamps = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in written}
    resumed = bake(gl, SMALL_BAKE, target)
    assert resumed == manifest and not partial.exists()
    kept = {n: ((target / "maps" / n).stat().st_ino, (target / "maps" / n).stat().st_mtime_ns)
            for n in stamps}
    assert kept == stamps, "finished maps kept, not made again"


def test_other_parameters_are_not_overwritten(gl, small, tmp_path):
    out, _ = small
    deeper = replace(SMALL_BAKE, surface=replace(SMALL_BAKE.surface, depth=1.2))
    bake(gl, SMALL_BAKE, tmp_path)
    before = (tmp_path / "manifest.json").read_bytes()
    with pytest.raises(CausticsError, match="--force"):
        bake(gl, deeper, tmp_path)
    assert (tmp_path / "manifest.json").read_bytes() == before
    assert bake(gl, deeper, tmp_path, force=True).params["surface"]["depth"] == 1.2


def test_rgb_half_bake(gl, tmp_path):
    params = replace(SMALL_BAKE, rgb=True, half=True, absorption=(0.5, 0.1, 0.05))
    manifest = bake(gl, params, tmp_path)
    assert manifest.channels == ("R", "G", "B")
    rec = manifest.maps[0]
    image = read_map(tmp_path, rec, ("R", "G", "B"))
    assert image.shape[-1] == 3
    totals = image.reshape(-1, 3).sum(0)
    assert totals[0] < totals[1] < totals[2], "red is absorbed most"
    stored = OpenEXR.File(str(tmp_path / rec.file), separate_channels=True).channels()
    assert {c: stored[c].pixels.dtype for c in "RGB"} == dict.fromkeys("RGB", np.float16)


SMALL_CLI = ["--depth", "1.0", "--tile-res", "24", "--kernel", "6", "--frames", "6",
             "--map-res", "32", "--seed", "11", "--amplitude", "0.004", "--min-wavelength",
             "0.1", "--max-wavelength", "0.45", "--loop-seconds", "1.0", "--quiet"]


def _cli(*args: str) -> tuple[int, str]:
    """Exit code and stderr lines of the CLI run in this process."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:   # argparse rejects bad usage this way
            code = exc.code
    return code, err.getvalue().strip()


def test_default_cli_options_and_manifest(tmp_path):
    done = run_caustics("bake", "--out", str(tmp_path), *SMALL_CLI)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    manifest = formats.read_manifest(tmp_path, formats.BAKE, "")
    assert BakeParams.from_dict(manifest["params"]) == SMALL_BAKE
    assert manifest["params_hash"] == SMALL_BAKE.digest()


@pytest.mark.parametrize("args,needle", [
    (["--depth", "-1"], "must be greater than 0"),
    (["--depth", "nan"], "not a finite number"),
    (["--depth", "0.001"], "every ray would miss the floor"),
    (["--map-res", "100000"], "map resolution"),
    (["--ior", "0.9"], "ior"),
    (["--sun", "0"], "sun elevation"),
    (["--absorption", "1,2"], "absorption"),
    (["--kernel", "12"], "kernel half-width"),
    (["--frobnicate"], "unrecognized arguments"),
])
def test_bad_input_is_one_clear_line(tmp_path, args, needle):
    code, err = _cli("bake", "--out", str(tmp_path / "o"), *SMALL_CLI, *args)
    assert code == 2
    assert needle in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o" / "manifest.json").exists()


def test_unwritable_out_is_a_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, err = _cli("bake", "--out", str(blocker / "sub"), *SMALL_CLI)
    assert code == 2
    assert str(blocker) in err and "--out" in err and len(err.splitlines()) == 1, err
    assert blocker.read_text() == "not a folder"


def test_jobs_give_identical_files(gl, small, tmp_path):
    out, manifest = small
    assert bake(gl, SMALL_BAKE, tmp_path, jobs=2) == manifest
    for rec in manifest.maps:
        assert (tmp_path / rec.file).read_bytes() == (out / rec.file).read_bytes()


def test_ctrl_c_on_the_cli_leaves_no_partial_file(tmp_path):
    """A real SIGINT in the middle of a bake: one line, exit 130, no temporary or
    half-written file and no bake yet; the same command then completes the bake."""
    out = tmp_path / "b"
    args = [sys.executable, "-m", "caustics", "bake", "--out", str(out), *SMALL_CLI,
            "--frames", "64"]
    # Ctrl-C reaches the child even when this run ignores it (a background job of a
    # non-interactive shell starts with SIGINT ignored, and children inherit that).
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    maps = staging_path(out) / "maps"
    deadline = time.monotonic() + 60
    while len(list(maps.glob("*.exr"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, f"expected an interrupted bake, got {proc.returncode}: {err}"
    assert "interrupted" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()
    assert [p for p in tmp_path.rglob("*") if ".tmp-" in p.name] == []
    for path in maps.glob("*.exr"):
        exr.read_exr(path)  # every file left behind is complete
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    manifest = formats.read_manifest(out, formats.BAKE, "")
    assert len(manifest["maps"]) == len(SMALL_BAKE.tiles) * 64


@pytest.mark.parametrize("damage", ["header cut", "truncated", "bit flip"])
def test_a_damaged_map_is_made_again(gl, small, tmp_path, damage):
    """Resume verifies every pixel it keeps (a checksum per map): a map cut short, or
    one whose compressed data still decodes to other values, is made again."""
    out, manifest = small
    bake(gl, SMALL_BAKE, tmp_path / "b")
    damaged = tmp_path / "b" / manifest.maps[5].file
    data = bytearray(damaged.read_bytes())
    if damage == "bit flip":
        data[len(data) // 2] ^= 0x10
    damaged.write_bytes(bytes(data[:{"header cut": 40, "truncated": len(data) // 2,
                                     "bit flip": len(data)}[damage]]))
    assert bake(gl, SMALL_BAKE, tmp_path / "b") == manifest
    assert damaged.read_bytes() == (out / manifest.maps[5].file).read_bytes()


def test_a_damaged_map_is_refused_when_read(small, tmp_path):
    out, manifest = small
    record = manifest.maps[3]
    shutil.copytree(out, tmp_path / "b")
    planes, attrs = exr.read_exr(tmp_path / "b" / record.file)
    planes["Y"][2, 2] += 1.0     # a well-formed EXR with other pixels than were baked
    exr.write_exr(tmp_path / "b" / record.file, planes, attributes=attrs)
    with pytest.raises(CausticsError, match="is damaged: its pixels do not match"):
        read_map(tmp_path / "b", record, ("Y",))
