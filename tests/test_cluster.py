"""`caustics bake --scheduler`: a bake on a Dask cluster equals a local one file for file.

One 2-worker LocalCluster (separate processes, like machines: each makes its
own GL context) serves every test of the module but the one that loses all the
workers of its own one-worker cluster.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import dask
import distributed
import pytest

from caustics.bake import cluster
from caustics.bake.run import bake
from caustics.core.errors import CausticsError, RunFailure
from caustics.io.atomic import staging_path

from .conftest import cli
from .golden import SMALL_BAKE
from .test_bake import SMALL_CLI
from .test_faults import _leftovers, _snapshot

pytestmark = pytest.mark.cluster


@pytest.fixture(scope="module")
def scheduler():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as local:
        yield local.scheduler_address


@pytest.fixture(scope="module")
def local_bake(shared_bake) -> Path:
    return shared_bake(SMALL_BAKE)  # in this process, as --jobs 1


@pytest.fixture
def sent(monkeypatch) -> list[tuple[int, tuple[int, ...]]]:
    """The (tile, frames) of every task the client sends."""
    made, real = [], cluster.tasks

    def spy(records, size):
        for task in real(records, size):
            made.append(task)
            yield task

    monkeypatch.setattr(cluster, "tasks", spy)
    return made


@pytest.mark.parametrize("task_frames", [None, 4])
def test_a_cluster_bake_equals_a_local_one_file_for_file(gl, scheduler, local_bake, tmp_path,
                                                         sent, task_frames):
    bake(gl, SMALL_BAKE, tmp_path / "bake", scheduler=scheduler, task_frames=task_frames)
    assert _snapshot(tmp_path / "bake") == _snapshot(local_bake)  # maps, manifest, sheet
    frames = SMALL_BAKE.surface.frames
    assert len(sent) == len(SMALL_BAKE.tiles) * (1 if task_frames is None else 2)
    assert {len(f) for _, f in sent} == ({frames} if task_frames is None else {4, frames - 4})


def test_an_interrupted_cluster_bake_resumes_sending_only_missing_maps(
        gl, scheduler, local_bake, tmp_path, sent):
    def ctrl_c(done: int, total: int, label: str) -> None:
        if done == 20:  # 20 maps received: some written, some maybe still queued
            raise KeyboardInterrupt

    out = tmp_path / "bake"
    with pytest.raises(KeyboardInterrupt):
        bake(gl, SMALL_BAKE, out, scheduler=scheduler, progress=ctrl_c)
    kept = {p.name for p in (staging_path(out) / "maps").iterdir()}
    total = len(SMALL_BAKE.tiles) * SMALL_BAKE.surface.frames
    assert 0 < len(kept) <= 20 and not out.exists()
    sent.clear()
    bake(gl, SMALL_BAKE, out, scheduler=scheduler)
    resent = {f"caustic_v{t:03d}.{f:04d}.exr" for t, fs in sent for f in fs}
    assert len(resent) == total - len(kept) and not resent & kept, "kept maps are not sent"
    assert _snapshot(out) == _snapshot(local_bake) and _leftovers(tmp_path) == []


def _die_on_first_map(marker: str) -> None:
    """Run on one worker: its next task kills the worker process (a lost machine)."""
    def die(*args: object) -> None:
        Path(marker).write_text(str(os.getpid()))
        os._exit(1)

    sys.modules["caustics.bake.cluster"]._render = die


def _fail_first_map(marker: str) -> None:
    """Run on one worker: its next task raises, once (a flaky driver)."""
    module = sys.modules["caustics.bake.cluster"]
    real = module._render

    def fail(*args: object) -> object:
        module._render = real
        Path(marker).write_text(str(os.getpid()))
        raise OSError("a flaky device")

    module._render = fail


@pytest.mark.parametrize("fault", [_die_on_first_map, _fail_first_map],
                         ids=["worker killed", "task raised"])
def test_a_lost_worker_or_failed_task_costs_only_its_tasks(gl, scheduler, local_bake,
                                                           tmp_path, fault):
    marker = tmp_path / "fault"
    with distributed.Client(scheduler, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60)
        victim = sorted(client.scheduler_info()["workers"])[0]
        client.run(fault, str(marker), workers=[victim])
    bake(gl, SMALL_BAKE, tmp_path / "bake", scheduler=scheduler)
    assert marker.is_file(), "the fault never fired: the test tested nothing"
    assert _snapshot(tmp_path / "bake") == _snapshot(local_bake)


def test_an_unreachable_scheduler_is_one_line_naming_it(tmp_path, monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 0.5)
    code, err = cli("bake", "--out", str(tmp_path / "b"), *SMALL_CLI,
                     "--scheduler", "tcp://127.0.0.1:9")
    assert code == 1 and len(err.splitlines()) == 1, err
    assert "tcp://127.0.0.1:9" in err and "dask scheduler" in err, err
    assert list(tmp_path.iterdir()) == [], "nothing is written"


@pytest.fixture
def impostor(request) -> Iterator[str]:
    """The tcp:// address of a listener that accepts and then sends ``request.param``
    (None: nothing, the connection held open), like a service on the wrong port."""
    server = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []

    def serve() -> None:
        with contextlib.suppress(OSError):  # the server closed: the test is over
            while True:
                conn, _ = server.accept()
                held.append(conn)
                if request.param is not None:
                    conn.sendall(request.param)

    threading.Thread(target=serve, daemon=True).start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    server.close()
    for conn in held:
        conn.close()


@pytest.mark.parametrize("impostor", [None, b"HTTP/1.1 400 Bad Request\r\n\r\n",
                                      (1).to_bytes(8, "little") + b"\xff" * 8],
                         ids=["silent", "http", "huge frame"], indirect=True)
def test_a_listener_that_is_no_dask_scheduler_is_one_line_in_time(tmp_path, monkeypatch,
                                                                    impostor):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    start = time.monotonic()
    code, err = cli("bake", "--out", str(tmp_path / "b"), *SMALL_CLI, "--scheduler", impostor)
    assert time.monotonic() - start < 5, "the answer is waited for CONNECT_TIMEOUT only"
    assert code == 1 and len(err.splitlines()) == 1, err
    assert f"{impostor} did not answer as a Dask scheduler" in err, err
    assert list(tmp_path.iterdir()) == [], "nothing is written"


def test_a_worker_address_is_refused_naming_the_scheduler(scheduler):
    with distributed.Client(scheduler, set_as_default=False) as client:
        client.wait_for_workers(1, timeout=60)
        worker = sorted(client.scheduler_info()["workers"])[0]
    with pytest.raises(CausticsError, match="is a Dask Worker, not a scheduler") as caught:
        cluster.check_scheduler(worker)
    assert caught.value.exit_code == 2


@pytest.mark.parametrize("address,needle", [
    ("tls://127.0.0.1:1", "distributed.comm.tls.ca-file"),
    ("ucx://127.0.0.1:1", "no working ucx:// transport"),
])
def test_a_transport_that_needs_what_caustics_lacks_is_one_line(tmp_path, address, needle):
    code, err = cli("bake", "--out", str(tmp_path / "b"), *SMALL_CLI, "--scheduler", address)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert needle in err and "tcp://" in err, err
    assert list(tmp_path.iterdir()) == [], "nothing is written"


@pytest.fixture
def lone_worker() -> Iterator[tuple[str, int]]:
    """A scheduler with one worker process and no nanny (nothing restarts it: a
    machine that goes away): the scheduler's address and the worker's process id."""
    # A second scheduler's HTTP server on a free port: 8787 is the module cluster's.  A
    # killed worker is dropped when its connection closes, and at the latest when it
    # misses heartbeats for worker-ttl: 5 s, not Dask's 5 minutes, so that a loaded
    # machine that misses the close cannot leave the test waiting.
    with dask.config.set({"distributed.scheduler.worker-ttl": "5s"}), \
            distributed.LocalCluster(n_workers=0, processes=True,
                                     dashboard_address=":0") as local:
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", local.scheduler_address,
             "--nthreads", "1", "--no-nanny", "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            with distributed.Client(local, set_as_default=False) as client:
                client.wait_for_workers(1, timeout=60)
            yield local.scheduler_address, worker.pid
        finally:
            worker.kill()
            worker.wait()


def test_a_bake_whose_workers_are_all_lost_fails_in_time_and_resumes(
        gl, lone_worker, scheduler, local_bake, tmp_path, monkeypatch):
    address, pid = lone_worker
    monkeypatch.setattr(cluster, "WORKERS_TIMEOUT", 1.0)
    monkeypatch.setattr(cluster, "WATCH_EVERY", 0.1)
    frames = SMALL_BAKE.surface.frames

    def lose_the_worker(done: int, total: int, label: str) -> None:
        if done == frames:  # the first tile's maps received: the last worker dies
            os.kill(pid, signal.SIGKILL)

    out = tmp_path / "bake"
    start = time.monotonic()
    with pytest.raises(RunFailure, match="lost its last worker") as caught:
        bake(gl, SMALL_BAKE, out, scheduler=address, progress=lose_the_worker)
    assert time.monotonic() - start < 60, "the bake ends WORKERS_TIMEOUT after the loss"
    message = str(caught.value)
    assert "\n" not in message and address in message and "re-run" in message, message
    kept = {p.name for p in (staging_path(out) / "maps").iterdir()}
    assert len(kept) >= frames and not out.exists(), "the maps received are kept"
    bake(gl, SMALL_BAKE, out, scheduler=scheduler)  # the same bake, on live workers
    assert _snapshot(out) == _snapshot(local_bake) and _leftovers(tmp_path) == []


@pytest.mark.parametrize("args,code,needle", [
    (["--scheduler", "tcp://127.0.0.1:9", "--jobs", "2"], 2, "not allowed with"),
    (["--scheduler", "no-port"], 2, "has no port 1 to 65535"),
    (["--task-frames", "2"], 2, "needs --scheduler"),
])
def test_bad_cluster_options_are_one_line(tmp_path, args, code, needle):
    got, err = cli("bake", "--out", str(tmp_path / "b"), *SMALL_CLI, *args)
    assert got == code and needle in err and len(err.splitlines()) == 1, err


def test_without_dask_the_fix_is_named(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails as if absent
    code, err = cli("bake", "--out", str(tmp_path / "b"), *SMALL_CLI,
                     "--scheduler", "tcp://127.0.0.1:9")
    assert code == 1 and "pip install caustics[cluster]" in err, err
    assert len(err.splitlines()) == 1


def test_scheduler_and_jobs_together_are_refused_by_the_library(gl, tmp_path):
    with pytest.raises(CausticsError, match="cannot be combined"):
        bake(gl, SMALL_BAKE, tmp_path, jobs=2, scheduler="tcp://127.0.0.1:9")
