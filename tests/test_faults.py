"""Fault injection: runs killed at random points, signals, dead workers, concurrent runs.

The invariant after anything: an output folder is either the old complete one
(byte for byte) or the new complete one, never a mixture; a killed bake resumes
to exactly the bytes of an uninterrupted one; nothing temporary is left once a
run completes.  Kill points come from a fixed RNG, so CI is deterministic in
what it tries; the machine's speed decides where in the run each one lands.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from caustics import formats
from caustics.formats.bake import BAKE
from caustics.io.atomic import staging_path

from .test_bake import SMALL_CLI

pytestmark = pytest.mark.subprocess

POOL_ARGS = ["--size", "4x3", "--quiet", "--preview", "gif"]
KILLS = 5   # kill points per test: enough to land before, during and after the switch


def _caustics(*args: str) -> list[str]:
    return [sys.executable, "-m", "caustics", *args]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(_caustics(*args), capture_output=True, text=True, timeout=300)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _leftovers(root: Path) -> list[str]:
    return sorted(str(p) for p in root.rglob("*")
                  if ".tmp-" in p.name or p.name.endswith((".partial", ".old")))


def _kill_after(args: list[str], delay: float, sig: int = signal.SIGKILL,
                after_hold: bool = False) -> subprocess.CompletedProcess | None:
    """Run ``args``, send ``sig`` after ``delay`` seconds (counted from the moment
    ``caustics/__main__.py`` holds the signals, if ``after_hold``); None if it
    finished first."""
    # SIGINT reaches the child even when this run ignores it (see test_bake's Ctrl-C test)
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    if after_hold:
        _wait_for_hold(proc)
    try:
        out, err = proc.communicate(timeout=delay)
        return subprocess.CompletedProcess(args, proc.returncode, out, err)
    except subprocess.TimeoutExpired:
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
        return subprocess.CompletedProcess(args, proc.returncode, out, err) \
            if sig != signal.SIGKILL else None


def _wait_for_hold(proc: subprocess.Popen, limit: float = 120) -> None:
    """Wait until ``proc`` catches SIGTERM: the first statements of
    ``caustics/__main__.py`` do, and nothing of the interpreter's own start-up does
    (the kernel's SigCgt mask in /proc, bit 14 for signal 15)."""
    status, start = Path(f"/proc/{proc.pid}/status"), time.monotonic()
    while time.monotonic() - start < limit and proc.poll() is None:
        caught = next((line.split()[1] for line in status.read_text().splitlines()
                       if line.startswith("SigCgt:")), "0")
        if int(caught, 16) >> (signal.SIGTERM - 1) & 1:
            return
        time.sleep(0.002)
    raise AssertionError(f"{proc.args} never held SIGTERM")


def _delays(duration: float, seed: int) -> list[float]:
    return sorted(np.random.default_rng(seed).uniform(0.1, 1.1 * duration, KILLS))


BAKE_SECONDS = []  # how long the reference bake took, for the kill points


@pytest.fixture(scope="module")
def baked(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("faults") / "bake"
    start = time.monotonic()
    done = _run("bake", "--out", str(out), *SMALL_CLI)
    BAKE_SECONDS.append(time.monotonic() - start)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def pools(baked, tmp_path_factory):
    """Reference pools of seeds 1 and 2, and how long one run takes."""
    root = tmp_path_factory.mktemp("reference")
    made, start = {}, time.monotonic()
    for seed in (1, 2):
        done = _run("pool", "--bake", str(baked), "--seed", str(seed),
                    "--out", str(root / str(seed)), *POOL_ARGS)
        assert done.returncode == 0, done.stderr
        made[seed] = _snapshot(root / str(seed))
    return made, (time.monotonic() - start) / 2


def test_a_killed_pool_leaves_the_old_pool_or_the_new_one(baked, pools, tmp_path):
    (old, new), duration = (pools[0][1], pools[0][2]), pools[1]
    out = tmp_path / "pool"
    seen = set()
    for delay in _delays(duration, seed=3):
        assert _run("pool", "--bake", str(baked), "--seed", "1", "--out", str(out),
                    *POOL_ARGS).returncode == 0
        _kill_after(_caustics("pool", "--bake", str(baked), "--seed", "2", "--out", str(out),
                              *POOL_ARGS), delay)
        now = _snapshot(out)
        assert now in (old, new), f"killed after {delay:.2f} s: a mixture of two pools"
        seen.add("old" if now == old else "new")
    done = _run("pool", "--bake", str(baked), "--seed", "2", "--out", str(out), *POOL_ARGS)
    assert done.returncode == 0, done.stderr
    assert _snapshot(out) == new and _leftovers(tmp_path) == []
    assert "old" in seen, "no kill landed before the switch: the test tested nothing"


def test_sigterm_is_handled_like_ctrl_c(baked, pools, tmp_path):
    old, duration = pools[0][1], pools[1]
    out = tmp_path / "pool"
    assert _run("pool", "--bake", str(baked), "--seed", "1", "--out", str(out),
                *POOL_ARGS).returncode == 0
    done = _kill_after(_caustics("pool", "--bake", str(baked), "--seed", "2", "--out",
                                 str(out), *POOL_ARGS), 0.5 * duration, signal.SIGTERM)
    if done.returncode != 0:   # not finished before the signal
        assert done.returncode == 143, done.stderr
        assert done.stderr.strip().endswith("re-run the same command to complete")
        assert "terminated" in done.stderr and len(done.stderr.strip().splitlines()) == 1
        assert _snapshot(out) == old and _leftovers(tmp_path) == []


def test_a_killed_bake_resumes_to_the_same_bytes(baked, tmp_path):
    out = tmp_path / "bake"
    args = _caustics("bake", "--out", str(out), *SMALL_CLI)
    reference = _snapshot(baked)
    for delay in _delays(BAKE_SECONDS[0], seed=4)[:3]:
        _kill_after(args, delay)
        assert not out.exists() or _snapshot(out) == reference, "a partial bake appeared"
    done = _run("bake", "--out", str(out), *SMALL_CLI)
    assert done.returncode == 0, done.stderr
    assert _snapshot(out) == reference
    assert _leftovers(tmp_path) == [], "stale temporary files were swept"


def test_two_runs_into_one_folder_do_not_interleave(baked, pools, tmp_path):
    out = tmp_path / "pool"
    args = [_caustics("pool", "--bake", str(baked), "--seed", str(s), "--out", str(out),
                      *POOL_ARGS) for s in (1, 2)]
    first = subprocess.Popen(args[0], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not staging_path(out).exists() and first.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    second = subprocess.run(args[1], capture_output=True, text=True, timeout=300)
    _, first_err = first.communicate(timeout=300)
    assert first.returncode == 0, first_err
    if second.returncode != 0:     # it found the first one writing
        assert second.returncode == 1 and "another caustics run is writing" in second.stderr
    assert _snapshot(out) in (pools[0][1], pools[0][2])


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def test_a_dead_worker_is_one_line_and_the_bake_resumes(baked, tmp_path):
    out = tmp_path / "bake"
    proc = subprocess.Popen(_caustics("bake", "--out", str(out), *SMALL_CLI, "--jobs", "2"),
                            stderr=subprocess.PIPE, text=True)
    deadline, workers = time.monotonic() + 60, []
    while time.monotonic() < deadline and not list((staging_path(out) / "maps").glob("*.exr")):
        time.sleep(0.01)
    workers = [k for k in _children(proc.pid)
               if b"multiprocessing" in Path(f"/proc/{k}/cmdline").read_bytes()]
    if workers:
        os.kill(max(workers), signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    if workers and proc.returncode != 0:
        assert proc.returncode == 1 and "worker process died" in err, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    done = _run("bake", "--out", str(out), *SMALL_CLI)
    assert done.returncode == 0, done.stderr
    assert _snapshot(out) == _snapshot(baked)


# Counted from the program's first statement: before it, the interpreter's own
# start-up (its site module: 40 ms here, over 0.5 s under load) prints its own traceback
# for a Ctrl-C, which no program can prevent.
@pytest.mark.parametrize("delay", [0.0, 0.02, 0.05, 0.1, 0.2, 0.4])
def test_an_early_ctrl_c_is_never_a_traceback(tmp_path, delay):
    done = _kill_after(_caustics("bake", "--out", str(tmp_path / "b"), *SMALL_CLI), delay,
                       signal.SIGINT, after_hold=True)
    assert "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) <= 1, done.stderr
    if done.returncode == -signal.SIGINT:
        # Only once the work is done: the interpreter, shutting down, no longer
        # turns a signal into an exception and dies of it quietly.
        formats.read_manifest(tmp_path / "b", BAKE, "the bake is complete")
    else:
        assert done.returncode in (0, 130), (done.returncode, done.stderr)
    assert formats.folder_kind(tmp_path / "b") in (None, BAKE.name)


def test_a_signal_after_the_command_returned_changes_nothing(tmp_path):
    """A SIGTERM that lands once the command has written and reported its output (as
    the interpreter shuts down) used to end the process with 143 and no word; the
    output is complete, so the command's own status stands."""
    script = ("import os, signal, sys; import caustics.__main__ as m; "
              "sys.argv = ['caustics', 'tiling', '3x2', '--quiet']; status = m.run(); "
              "os.kill(os.getpid(), signal.SIGTERM); os.kill(os.getpid(), signal.SIGINT); "
              "print('status', status)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert done.returncode == 0 and "status 0" in done.stdout, done.stderr
    assert done.stderr == ""
