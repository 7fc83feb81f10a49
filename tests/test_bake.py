"""`caustics bake`: maps, manifest, energy, CPU reference, golden images, robustness."""

from __future__ import annotations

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

from caustics.bake.run import bake
from caustics.cli import main
from caustics.core.errors import CausticsError
from caustics.formats.bake import load_bake, read_map
from caustics.io import exr
from caustics.io.atomic import staging_path
from caustics.model.params import BakeParams
from caustics.model.reference import reference_map
from caustics.water.surface import SurfaceSynthesizer

from .conftest import cli, run_caustics
from .golden import GOLDEN_MAPS, SMALL_BAKE, SMALL_SHARED, compare, golden_path

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def small(shared_bake):
    out = shared_bake(SMALL_BAKE)
    return out, load_bake(out).manifest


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


def test_no_two_frames_of_a_loop_are_the_same_map(small):
    """The loop moves: within every variant each frame is its own picture (a strobe
    of two alternating maps was once baked at some frame counts)."""
    out, manifest = small
    for variant in sorted({r.variant for r in manifest.maps}):
        maps = [read_map(out, _record(manifest, variant, f), ("Y",))
                for f in range(SMALL_BAKE.surface.frames)]
        scale = max(float(np.abs(m).max()) for m in maps)
        for a in range(len(maps)):
            for b in range(a + 1, len(maps)):
                assert np.abs(maps[a] - maps[b]).max() > 1e-3 * scale, (variant, a, b)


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
def small_shared(shared_bake):
    out = shared_bake(SMALL_SHARED)
    return out, load_bake(out).manifest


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


def test_an_interrupted_forced_bake_keeps_its_maps_and_resumes(gl, small, tmp_path,
                                                               monkeypatch):
    """The reported loss: Ctrl-C during ``bake --force`` deleted the 378 finished maps,
    then said earlier results were kept.  They are, and a rerun finishes the bake;
    maps an interrupted bake of other parameters left go only with --force."""
    out, manifest = small
    target = tmp_path / "b"
    deeper = replace(SMALL_BAKE, surface=replace(SMALL_BAKE.surface, depth=1.2))
    real_write, calls = exr.write_exr, []

    def flaky(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 15:
            raise KeyboardInterrupt
        return real_write(path, *args, **kwargs)

    monkeypatch.setattr(exr, "write_exr", flaky)
    with pytest.raises(KeyboardInterrupt):
        bake(gl, deeper, target)  # an interrupted bake of other parameters
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        bake(gl, SMALL_BAKE, target, force=True)
    monkeypatch.setattr(exr, "write_exr", real_write)
    written = sorted((staging_path(target) / "maps").iterdir())
    assert len(written) == 14, "the forced bake's finished maps are kept, the others gone"
    stamps = {p.name: p.stat().st_ino for p in written}
    assert bake(gl, SMALL_BAKE, target, force=True) == manifest
    assert {n: (target / "maps" / n).stat().st_ino for n in stamps} == stamps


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


SMALL_CLI = ["--depth", "1.0", "--tile-res", "24", "--kernel", "6", "--frames", "7",
             "--map-res", "32", "--seed", "11", "--amplitude", "0.004", "--min-wavelength",
             "0.1", "--max-wavelength", "0.45", "--loop-seconds", "1.0", "--quiet"]


@pytest.mark.subprocess
def test_default_cli_options_and_manifest(tmp_path):
    done = run_caustics("bake", "--out", str(tmp_path), *SMALL_CLI)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    manifest = load_bake(tmp_path).manifest  # every map checked
    assert BakeParams.from_dict(manifest.params) == SMALL_BAKE
    assert manifest.params_hash == SMALL_BAKE.digest()


@pytest.mark.parametrize("args,needle", [
    (["--depth", "-1"], "must be greater than 0"),
    (["--depth", "nan"], "not a finite number"),
    (["--depth", "0.001"], "every ray would miss the floor"),
    (["--map-res", "100000"], "map resolution"),
    (["--ior", "0.9"], "ior"),
    (["--sun", "0"], "sun elevation"),
    (["--absorption", "1,2"], "absorption"),
    (["--kernel", "12"], "kernel half-width"),
    (["--frames", "6"], "repeat every 3 frames"),   # all waves on harmonic 2: a strobe
    (["--frames", "4"], "slow enough for 4 frames"),
    (["--frobnicate"], "unrecognized arguments"),
])
def test_bad_input_is_one_clear_line(tmp_path, args, needle):
    code, err = cli("bake", "--out", str(tmp_path / "o"), *SMALL_CLI, *args)
    assert code == 2
    assert needle in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o" / "manifest.json").exists()


def test_unwritable_out_is_a_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, err = cli("bake", "--out", str(blocker / "sub"), *SMALL_CLI)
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
    assert len(load_bake(out).manifest.maps) == len(SMALL_BAKE.tiles) * 64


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


# --- --jobs auto: one process on hardware GL, one per core on a software rasteriser ---

@pytest.mark.parametrize("renderer,software", [
    ("llvmpipe (LLVM 15.0.6, 256 bits)", True),
    ("softpipe", True),
    ("Software Rasterizer", True),   # Mesa's classic swrast
    ("Mesa Intel(R) UHD Graphics 620 (KBL GT2)", False),
    ("NVIDIA GeForce RTX 4090/PCIe/SSE2", False),
    ("Apple M1", False),
])
def test_software_rasteriser_rule(renderer, software):
    from caustics.gl.info import software_rasteriser

    assert software_rasteriser(renderer) is software


def test_auto_jobs_are_capped_by_tiles_and_memory():
    from caustics.bake.run import AUTO, choose_jobs
    from caustics.core.limits import MEMORY_BUDGET

    assert choose_jobs(AUTO, "llvmpipe", tasks=73, worker_bytes=1, cores=8)[0] == 8
    count, why = choose_jobs(AUTO, "llvmpipe", tasks=3, worker_bytes=1, cores=8)
    assert count == 3 and "3 tiles" in why, why
    count, why = choose_jobs(AUTO, "llvmpipe", tasks=73, worker_bytes=MEMORY_BUDGET / 2.5,
                             cores=8)
    assert count == 2 and "memory" in why, why
    assert choose_jobs(AUTO, "llvmpipe", 73, 2 * MEMORY_BUDGET, cores=8)[0] == 1
    assert choose_jobs(AUTO, "NVIDIA GeForce RTX 4090/PCIe/SSE2", 73, 1, cores=8)[0] == 1
    count, why = choose_jobs(AUTO, "llvmpipe", tasks=73, worker_bytes=1, cores=128)
    assert count == 64 and "at most 64" in why, why
    assert choose_jobs(5, "llvmpipe", 73, 1, cores=8) == (5, "--jobs 5")
    count, why = choose_jobs(AUTO, "llvmpipe", 73, 1, cores=8, cells=999_999)
    assert count == 1 and "a small bake" in why, why  # a second worker costs more to start
    assert choose_jobs(AUTO, "llvmpipe", 73, 1, cores=8, cells=10**6)[0] == 8


class _Reached(Exception):
    """Raised by the stub of the bake's workers: the choice reached them."""


class _FakeContext:
    def __init__(self, renderer: str) -> None:
        self.info = {"GL_RENDERER": renderer}


def _fake_gl(renderer: str) -> object:
    from caustics.gl.context import GL

    return GL(_FakeContext(renderer), "egl")  # enough for choosing the workers; no GL


@pytest.fixture
def jobs_reaching_the_bake(monkeypatch):
    """The ``jobs`` that reach the bake's workers (no map is made): a list filled by a
    stub of ``caustics.bake.run._bake_records``."""
    from caustics.bake import run as bake_run

    seen: list[object] = []
    monkeypatch.setattr(bake_run, "AUTO_MIN_CELLS", 0)  # these small bakes count as large

    def stub(gl, params, sources, progress, jobs, *args, **kwargs):
        seen.append(jobs)
        raise _Reached

    monkeypatch.setattr(bake_run, "_bake_records", stub)
    return seen


@pytest.mark.parametrize("renderer,cores,expected,words", [
    ("llvmpipe (LLVM 15.0.6, 256 bits)", 1, 1,
     "on 1 process (llvmpipe, a software rasteriser: one per core)"),
    ("llvmpipe (LLVM 15.0.6, 256 bits)", 3, 3,
     "on 3 processes (llvmpipe, a software rasteriser: one per core)"),
    ("NVIDIA GeForce RTX 4090/PCIe/SSE2", 3, 1,
     "on 1 process (NVIDIA GeForce RTX 4090/PCIe/SSE2, hardware GL: one process)"),
])
def test_cli_jobs_auto_follows_the_renderer_and_the_affinity(
        tmp_path, monkeypatch, capsys, jobs_reaching_the_bake, renderer, cores, expected,
        words):
    from caustics.commands import bake as bake_command

    monkeypatch.setattr(bake_command, "create_context", lambda backend=None: _fake_gl(renderer))
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: set(range(cores)))
    loud = [a for a in SMALL_CLI if a != "--quiet"]
    for extra in ([], ["--jobs", "auto"], ["--jobs", "AUTO", "--quiet"]):
        with pytest.raises(_Reached):
            main(["bake", "--out", str(tmp_path / "b"), *loud, *extra])
        first = capsys.readouterr().err.strip()
        if "--quiet" in extra:
            assert first == ""
        else:
            assert first.startswith(f"bake: {tmp_path / 'b'}: 7 frames, 2 harmonics (2-3 of "
                                    "the 1 s loop), waves 0.128-0.444 m") and \
                f"depth 1 m {words}; note:" in first and len(first.splitlines()) == 1, first
    assert jobs_reaching_the_bake == [expected] * 3


def test_cli_jobs_n_is_kept_and_the_library_takes_auto(tmp_path, monkeypatch, capsys,
                                                      jobs_reaching_the_bake):
    from caustics.commands import bake as bake_command

    llvmpipe = _fake_gl("llvmpipe (LLVM 15.0.6, 256 bits)")
    monkeypatch.setattr(bake_command, "create_context", lambda backend=None: llvmpipe)
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 2, 5})
    with pytest.raises(_Reached):
        main(["bake", "--out", str(tmp_path / "b"), *SMALL_CLI[:-1], "--jobs", "2"])
    assert "depth 1 m on 2 processes (--jobs 2); note:" in capsys.readouterr().err
    with pytest.raises(_Reached):
        bake(llvmpipe, SMALL_BAKE, tmp_path / "c", jobs="auto")
    assert jobs_reaching_the_bake == [2, 3]
    for bad in (0, -1, "abc", 2.0):
        with pytest.raises(CausticsError, match="must be 'auto' or 1 or more"):
            bake(llvmpipe, SMALL_BAKE, tmp_path / "d", jobs=bad)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("value", ["0", "-1", "abc", "", "65"])
def test_bad_jobs_are_one_line(tmp_path, value):
    code, err = cli("bake", "--out", str(tmp_path / "o"), *SMALL_CLI, "--jobs", value)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "--jobs" in err and "auto or 1 to 64" in err, err
    assert not (tmp_path / "o").exists()
