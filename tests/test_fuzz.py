"""Hostile input over the whole command line, property-based (hypothesis).

Any arguments -- a subcommand, then a subset of its options with values drawn from
valid small ones, boundaries, huge numbers, NaN and infinities, negatives, garbage
and empty strings -- end with exit status 0, 1 or 2, never a traceback, and a
failure is exactly one line on stderr.  Two layers:

* in-process: :func:`caustics.cli.main` with the GL and writing steps replaced by a
  stub that checks what reached it; many examples, the validation paths only;
* subprocess: ``python -m caustics`` under a 4 GiB address-space limit and a 60 s
  timeout, with every output path inside a fresh temporary folder; real runs.

Both layers draw their examples command by command (:data:`COMMANDS`), so that every
command that writes a folder (:data:`WRITING`) is run, and each writing command's
base line (:data:`BASE`, before any drawn option) is checked to be a real run that
writes its folder.

Valid values are kept small (tile-res <= 16, frames <= 4, map-res <= 32, pools up to
4x4), so the runs that are accepted take about a second.  Both layers are
derandomized, so CI runs the same examples every time.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import resource
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from unittest import mock

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from caustics import cli
from caustics.commands import bake as bake_command
from caustics.commands import export as export_command
from caustics.commands import info as info_command
from caustics.commands import pool as pool_command
from caustics.commands import render as render_command
from caustics.commands import surface as surface_command
from caustics.commands import tiling as tiling_command
from caustics.core import limits
from caustics.formats import MANIFEST, folder_kind

pytestmark = pytest.mark.fuzz

ADDRESS_SPACE = 4 * 2**30
TIMEOUT_S = 60

# Values that are no value for most options, or a boundary of many.
HOSTILE = ["0", "-0", "1", "-1", "2", "0.5", "-0.5", "1e-300", "-1e-300", "1e300", "-1e300",
           "1e400", "nan", "-nan", "inf", "-inf", "Infinity", "9" * 40, "1e", "0x10", "1_000",
           "", " ", "abc", "--", "1,2", "1,2,3", ",", "+5", "\u0663", "\u00e9", "\udcff", "-3x2",
           "4x4"]
FLAG = None  # an option without a value

# Tokens replaced per example by a path inside its temporary folder.
NEW, TMP, FILE, UNDER_FILE, LONG, NESTED, BAKE, POOL, TILES, MISSING = (
    "<new>", "<tmp>", "<file>", "<under-file>", "<long>", "<nested>", "<bake>", "<pool>",
    "<tiles>", "<missing>")
OUT_PATHS = [NEW, NEW, TMP, FILE, UNDER_FILE, LONG, NESTED, "", " "]

GL = {"--gl": ["auto", "egl", "osmesa", "vulkan", ""], "--quiet": [FLAG]}
WATER = {
    "--frames": ["2", "3", "4", "1", "4097"],
    "--tile-res": ["4", "8", "16", "3", "4097", "20000"],
    "--kernel": ["1", "2", "3", "4", "100"],
    "--tile-size": ["0.5", "1", "0.009", "101"],
    "--seed": ["0", "7", str(limits.MAX_SEED), str(limits.MAX_SEED + 1)],
    "--model": ["dispersive", "stam", "tessendorf"],
    "--spectrum": ["phillips", "jonswap", "pm"],
    "--fetch": ["1", "30", "1e6", "0.99", "2e6"],
    "--peak-enhancement": ["1", "3.3", "10", "0.9", "11"],
    "--wind-speed": ["0.1", "3", "50", "0.09", "51"],
    "--wind-dir": ["0", "-7", "7", "1e300"],
    "--amplitude": ["auto", "AUTO", "0.001", "0.004", "0.03", "1e300"],
    "--depth": ["0.5", "1", "2", "1000", "1001", "0.001", "1e-6", "1e300"],
    "--min-wavelength": ["0.2", "0.3", "0.4"],
    "--max-wavelength": ["0.5", "0.9", "1.9", "100"],
    "--loop-seconds": ["0.5", "1", "0.1", "0.09", "3600", "3601"],
    "--sun": ["90", "45,135", "1,0", "0.9", "60,-1e300", "60,90,1"],
    "--ior": ["1.1", "1.333", "2.5", "1.09", "2.51", "1e100"],
}
OPTIONS = {
    "info": dict(GL),
    "tiling": {"--seed": [*WATER["--seed"], "4294967295", "4294967296"],
               "--origin": ["0,0", "-5,1000000", "16777216,0", "1,2,3", ","],
               "--periodic": [FLAG], "--json": OUT_PATHS,
               "--png": OUT_PATHS, "--tile-pixels": ["5", "24", "256", "4", "257", "0"]},
    "surface": {"--quiet": [FLAG], "--out": OUT_PATHS, "--force": [FLAG], **WATER},
    "bake": {**GL, "--out": OUT_PATHS, **WATER,
             "--map-res": ["8", "16", "32", "7", "8193"], "--rgb": [FLAG],
             "--absorption": ["0", "0.1", "0.1,0.2,0.3", "100", "101", "-1,1,1"],
             "--no-fresnel": [FLAG], "--half": [FLAG], "--jobs": ["1", "2", "65"],
             "--force": [FLAG], "--task-frames": ["1", "3", "0"],
             # addresses refused at once (an unreachable one waits CONNECT_TIMEOUT)
             "--scheduler": ["no-port", "http://x:1", ""]},
    "pool": {**GL, "--bake": [BAKE, BAKE, MISSING, TMP, FILE, "", " "],
             "--size": ["1x1", "2x2", "4x4", "0x3", "-3x2", "3x-2", "100000x100000",
                        "3000x3", "2.5x2", " 2 X 2 "],
             "--seed": WATER["--seed"],
             "--frames": ["0", "0-1", "1", "0,1", "2", "0-99999999999", "-1", "1-0", ","],
             "--periodic": [FLAG], "--direct": [FLAG], "--no-surface": [FLAG],
             "--out": [*OUT_PATHS, BAKE], "--png-bits": ["8", "16", "4"],
             "--preview": ["gif", "none", "mp4"], "--no-walls": [FLAG],
             "--freeboard": ["0", "0.3", "-0.1", "nan", "1e9"], "--force": [FLAG]},
}
OPTIONS["export tiles"] = {"--bake": OPTIONS["pool"]["--bake"],
                           "--frames": OPTIONS["pool"]["--frames"],
                           "--out": OPTIONS["pool"]["--out"], "--png-bits": ["8", "16", "4"],
                           "--budget": ["16MiB", "full", "1KiB", "0", "1e400MiB", "64 MiB",
                                        "3.5GB", "12 parsecs", "-5MiB", "99999999999999GiB"],
                           "--encoding": ["compressed", "unorm16", "float", "astc"],
                           "--quiet": [FLAG], "--force": [FLAG]}
POOLS = [POOL, POOL, MISSING, TMP, FILE, BAKE, "", " "]
PICTURE = ["32x18", "64x36", "2x2", "101x50", "0x0", "16386x2", "8192x8192", "-2x2"]
# --camera takes three words: each value is split at "|".
CAMERAS = ["-1,-1,2|1,1,-0.5|45", "1,1,0.5|1,1,0.5|45", "1e30,0,5|1,1,0|45",
           "3000,0,5|1,1,0|45", "1,1,-5|1,1,-6|45", "nan,0,1|0,0,0|45", "1,1,2|0,0,0|180",
           "1,1,2|0,0,0", "0,0,9|1,1,0|0"]
OPTIONS["render pool"] = {**GL, "--pool": POOLS, "--size": PICTURE,
                          "--frames": OPTIONS["pool"]["--frames"], "--camera": CAMERAS,
                          "--no-video": [FLAG], "--preset": ["fig7", "fig8", "fig9"],
                          "--albedo": [FILE, MISSING, TMP, BAKE], "--out": [*OUT_PATHS, POOL],
                          "--tiles": [TILES, TILES, BAKE, POOL, MISSING, FILE, ""],
                          "--force": [FLAG]}
OPTIONS["render ocean"] = {**GL, "--bake": OPTIONS["pool"]["--bake"], "--size": PICTURE,
                           "--frames": OPTIONS["pool"]["--frames"], "--camera": CAMERAS,
                           "--no-video": [FLAG], "--lod": ["on", "off", "auto", ""],
                           "--shallow": [FLAG],
                           "--tiles": ["2x2", "1x1", "0x2", "65x64",
                                                             "1000x1000", "3x-1"],
                           "--seed": OPTIONS["tiling"]["--seed"],
                           "--sun": WATER["--sun"], "--out": [*OUT_PATHS, BAKE],
                           "--force": [FLAG]}
# The exports of a pool: its path, an --albedo image, an --out, --quiet and --force.
POOL_EXPORT = {"--pool": POOLS, "--albedo": [FILE, MISSING, TMP],
               "--out": [*OUT_PATHS, POOL], "--quiet": [FLAG], "--force": [FLAG]}
OPTIONS["export gltf"] = {**POOL_EXPORT, "--frame": ["0", "1", "-1", "99999", "x"]}
OPTIONS["export blender"] = dict(POOL_EXPORT)
OPTIONS["export web"] = {**POOL_EXPORT,
                         "--tiles": [TILES, TILES, BAKE, POOL, MISSING, TMP, FILE, ""]}
SIZES = ["1x1", "8x5", "34x21", "100000x1", "1x100000", "100000x100000", "0x3", "-3x2",
         "3x-2", "abc", "", "2.5x2", "9" * 40 + "x1"]
# Small valid runs: drawn options come after these, so they override them.
SMALL = ["--tile-res", "8", "--frames", "3", "--min-wavelength", "0.3", "--loop-seconds", "0.5",
         "--quiet"]
BASE = {"info": ["--quiet"], "tiling": [],
        "surface": [*SMALL, "--out", NEW],
        "bake": [*SMALL, "--map-res", "8", "--out", NEW],
        "pool": ["--bake", BAKE, "--size", "2x2", "--out", NEW, "--quiet"],
        "export tiles": ["--bake", BAKE, "--out", NEW, "--quiet"],
        "render pool": ["--pool", POOL, "--size", "32x18", "--frames", "0", "--no-video",
                        "--out", NEW, "--quiet"],
        "render ocean": ["--bake", BAKE, "--size", "32x18", "--tiles", "2x2", "--frames", "0",
                         "--no-video", "--out", NEW, "--quiet"],
        "export gltf": ["--pool", POOL, "--out", NEW, "--quiet"],
        "export blender": ["--pool", POOL, "--out", NEW, "--quiet"],
        "export web": ["--pool", POOL, "--tiles", TILES, "--out", NEW, "--quiet"]}
# Every command that writes a folder, and the folder kind its base line writes.
WRITING = {"bake": "caustics-bake", "surface": "caustics-surface", "pool": "caustics-pool",
           "render pool": "caustics-render", "render ocean": "caustics-render",
           "export tiles": "caustics-tiles", "export gltf": "caustics-gltf",
           "export blender": "caustics-blender", "export web": "caustics-web"}
# The examples' commands: "none" is no or an unknown subcommand, or a top-level option.
COMMANDS = [*WRITING, "info", "tiling", "none"]


@st.composite
def command_lines(draw: st.DrawFn, command: str) -> list[str | None]:
    """A command line of ``command`` with path tokens: subcommand, base options, drawn
    options."""
    if command == "none":
        return draw(st.sampled_from([[], ["bogus"], ["--version"], ["--frobnicate"], [""]]))
    args: list[str | None] = command.split()  # "render pool": a subcommand's subcommand
    if command == "tiling":
        args.append(draw(st.sampled_from(SIZES)))
    args += BASE[command]
    table = OPTIONS[command]
    for option in draw(st.lists(st.sampled_from(sorted(table)), max_size=6, unique=True)):
        value = draw(st.one_of(st.sampled_from(table[option]), st.sampled_from(HOSTILE))
                     if table[option] != [FLAG] else st.just(FLAG))
        args += [option] if value is FLAG else [option, *value.split("|")]
    if draw(st.integers(0, 9)) == 0:  # now and then a stray word or an unknown option
        args.append(draw(st.sampled_from(["stray", "--frobnicate", "-x", "--"])))
    return args


def resolve(args: list[str], tmp: Path, inputs: tuple[Path, Path, Path]) -> list[str]:
    """Replace the path tokens by paths inside ``tmp`` (a new one for each <new>) and
    by the small bake, pool and tiles export ``inputs``."""
    (tmp / "file.txt").write_text("not a folder\n")
    new = iter(range(100))
    paths = {TMP: tmp, FILE: tmp / "file.txt", UNDER_FILE: tmp / "file.txt" / "x",
             LONG: tmp / ("n" * 300), NESTED: tmp / "a" / "b" / "c", BAKE: inputs[0],
             POOL: inputs[1], TILES: inputs[2], MISSING: tmp / "missing"}
    return [str(tmp / f"new{next(new)}") if a == NEW else str(paths.get(a, a)) for a in args]


def check_outcome(code: object, err: str) -> None:
    """Exit 0, 1 or 2; no traceback; a failure is one line naming the command."""
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err, err
    if code != 0:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("caustics"), err


@pytest.fixture(scope="module")
def small_bake(tmp_path_factory) -> tuple[Path, Path, Path]:
    """A bake the pool, ocean and tiles examples read (17 tiles x 3 frames of 8 px
    maps), a 2x2 pool of its whole loop the render and pool exports read, and its
    tiles export that render pool --tiles and export web read."""
    root = tmp_path_factory.mktemp("fuzz")
    assert cli.main(["bake", *SMALL, "--map-res", "8", "--out", str(root / "bake")]) == 0
    assert cli.main(["pool", "--bake", str(root / "bake"), "--size", "2x2", "--quiet",
                     "--out", str(root / "pool")]) == 0
    assert cli.main(["export", "tiles", "--bake", str(root / "bake"), "--quiet",
                     "--encoding", "unorm16", "--out", str(root / "tiles")]) == 0
    return root / "bake", root / "pool", root / "tiles"


@pytest.mark.parametrize("command", sorted(WRITING))
def test_each_writing_commands_base_line_writes_its_folder(command, small_bake, tmp_path):
    """The line every example of ``command`` starts from is a real run (exit 0, no
    output on stderr with --quiet) that writes a complete folder of its kind, so the
    drawn options are tried against runs that work, not only against refusals."""
    args = resolve([*command.split(), *BASE[command]], tmp_path, small_bake)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(args)
    assert (code, err.getvalue()) == (0, "")
    out = Path(args[args.index("--out") + 1])
    assert folder_kind(out) == WRITING[command]
    assert (out / ("tiles.json" if command == "export tiles" else MANIFEST)).is_file()


# --- in-process: the validation paths ------------------------------------------------


class Reached(Exception):
    """Raised by the stubs: the input passed every check and reached the library."""


def _reached_bake(gl: object, params: object, out: Path, **kwargs: object) -> None:
    # What reaches the bake is plausible: a finite amplitude, an estimate in budget.
    assert math.isfinite(params.rendered_surface.amplitude)
    assert 0 < params.rendered_surface.amplitude <= params.surface.water.max_wavelength / 20
    assert params.memory_estimate() <= limits.MEMORY_BUDGET
    assert str(out).strip()
    raise Reached


def _reached_pool(gl: object, bake: object, out: Path, options: object,
                  progress: object = None, force: bool = False) -> None:
    assert options.memory_estimate(bake.params) <= limits.MEMORY_BUDGET
    assert str(out).strip()
    raise Reached


def _reached(*args: object, **kwargs: object) -> None:
    raise Reached


def run_in_process(args: list[str]) -> tuple[object, str]:
    """``cli.main(args)`` -> (exit status or 'reached', stderr)."""
    err, out = io.StringIO(), io.StringIO()
    stubs = [mock.patch.object(bake_command, "bake", _reached_bake),
             mock.patch.object(bake_command, "create_context", lambda *a: None),
             mock.patch.object(surface_command, "export_surface", _reached),
             mock.patch.object(pool_command, "make_pool", _reached_pool),
             mock.patch.object(pool_command, "create_context", lambda *a: None),
             mock.patch.object(export_command, "export_tiles", _reached),
             mock.patch("caustics.exports.gltf.export_gltf", _reached),
             mock.patch("caustics.exports.blender.export_blender", _reached),
             mock.patch("caustics.exports.web.export_web", _reached),
             mock.patch.object(render_command, "_render", _reached),
             mock.patch.object(info_command, "create_context", _reached),
             mock.patch.object(tiling_command, "write_png", _reached),
             mock.patch.object(tiling_command.tiling, "image", _reached),
             mock.patch.object(tiling_command.tiling_format, "write", _reached)]
    with contextlib.ExitStack() as stack:
        for stub in stubs:
            stack.enter_context(stub)
        stack.enter_context(contextlib.redirect_stderr(err))
        stack.enter_context(contextlib.redirect_stdout(out))
        try:
            code: object = cli.main(args)
        except SystemExit as exc:  # argparse: --help, --version, usage errors
            code = exc.code
        except Reached:
            code = "reached"
    return code, err.getvalue()


def for_examples(command: str, examples: int,
                 check: Callable[[list[str | None]], None]) -> None:
    """``check`` each of ``examples`` command lines of ``command`` (derandomized)."""
    @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])
    @given(args=command_lines(command))
    def drawn(args: list[str | None]) -> None:
        check(args)

    drawn()


IN_PROCESS = 50  # examples a command: 600 in all, about 15 s here


@pytest.mark.parametrize("command", COMMANDS)
def test_any_arguments_are_checked_in_one_line(command, small_bake):
    def check(args: list[str | None]) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            code, err = run_in_process(resolve(args, Path(tmp), small_bake))
        event(f"exit {code}")
        if code == "reached":
            assert err == "", err
        else:
            check_outcome(code, err)

    for_examples(command, IN_PROCESS, check)


# --- subprocess: real runs under a memory and time cap ---------------------------------


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


# One BLAS thread: on a many-core machine each would reserve address space of its own.
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


SUBPROCESS = 8  # examples a command: 96 in all, about 70 s here


@pytest.mark.parametrize("command", COMMANDS)
def test_any_arguments_end_cleanly_within_memory_and_time(command, small_bake):
    def check(args: list[str | None]) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            done = subprocess.run([sys.executable, "-m", "caustics",
                                   *resolve(args, Path(tmp), small_bake)],
                                  cwd=tmp, capture_output=True, text=True, errors="replace",
                                  timeout=TIMEOUT_S, preexec_fn=_limit_memory, env=ENV)
        event(f"exit {done.returncode}")
        check_outcome(done.returncode, done.stderr)

    for_examples(command, SUBPROCESS, check)
