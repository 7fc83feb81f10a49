"""The render folder's frames and its looping MP4 and GIF (caustics.io.video, formats.render)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from caustics import formats
from caustics.core.errors import CausticsError, RunFailure
from caustics.formats import render
from caustics.io import exr, tone, video

FRAMES, WIDTH, HEIGHT = 24, 64, 48
FPS = 30 / 8  # loop frames / loop seconds: 3.75, not a whole number


def loop_frames(n: int = FRAMES, width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """A smooth coloured pattern drifting one period over ``n`` frames: frame n would be
    frame 0, so the sequence loops.  uint8 (n, height, width, 3)."""
    y, x = np.mgrid[0:height, 0:width] / np.array([height, width])[:, None, None]
    t = 2 * np.pi * np.arange(n)[:, None, None] / n
    rgb = [0.5 + 0.4 * np.sin(2 * np.pi * x + t) * np.cos(2 * np.pi * y),
           0.5 + 0.4 * np.cos(2 * np.pi * (x + y) - t),
           0.5 + 0.3 * np.sin(t + 2 * np.pi * y)]
    return np.rint(np.stack(rgb, -1) * 255).astype(np.uint8)


def encode(folder, frames: np.ndarray, fps: float = FPS) -> dict[str, str]:
    folder.mkdir(exist_ok=True)
    height, width = frames.shape[1:3]
    with render.LoopVideo(folder, fps, (width, height)) as loop:
        for frame in frames:
            loop.add(frame)
    return loop.close()  # a second close only returns the names


@pytest.fixture(scope="module")
def loop_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("loop")
    encode(folder, loop_frames())
    return folder


def test_mp4_keeps_frames_size_rate_and_pixels(loop_dir):
    frames, fps = video.read_mp4(loop_dir / render.MP4)
    assert frames.shape == (FRAMES, HEIGHT, WIDTH, 3)
    assert fps == pytest.approx(FPS, abs=0.005)  # ffmpeg reports two decimals
    error = np.abs(frames.astype(int) - loop_frames())
    # yuv420p keeps one chroma sample per 2x2 pixels and H.264 (CRF 18) quantises:
    # measured mean 3.7, 99th percentile 13 of 255 here; a lost frame, a flip or
    # a wrong colour matrix gives errors of tens.
    assert error.mean() < 6
    assert np.percentile(error, 99) < 20


def test_mp4_colours_are_exact_where_flat(tmp_path):
    # Flat colours have no chroma subsampling error: only the 8-bit limited-range
    # YCbCr rounding (and CRF) is left, 3 levels; a BT.601/BT.709 mix-up moves
    # saturated colours by 10 or more.
    colours = np.array([(200, 30, 40), (20, 180, 60), (30, 40, 220), (250, 250, 10)],
                       np.uint8)
    encode(tmp_path, np.broadcast_to(colours[:, None, None], (4, 16, 16, 3)).copy(), fps=6)
    frames, _ = video.read_mp4(tmp_path / render.MP4)
    assert np.abs(frames[:, 8, 8].astype(int) - colours).max() <= 3


def test_mp4_last_frame_leads_into_first(loop_dir):
    frames = video.read_mp4(loop_dir / render.MP4)[0].astype(float)
    steps = np.abs(np.diff(frames, axis=0)).mean(axis=(1, 2, 3))
    seam = np.abs(frames[0] - frames[-1]).mean()
    assert seam <= 1.5 * np.median(steps)


def test_gif_holds_the_frames_and_loops_at_the_frame_rate(loop_dir):
    with Image.open(loop_dir / render.GIF) as gif:
        assert gif.info["loop"] == 0
        assert gif.size == (WIDTH, HEIGHT)
        assert gif.n_frames == FRAMES
        delays, errors = [], []
        for frame, expected in zip(ImageSequence.Iterator(gif), loop_frames(), strict=True):
            delays.append(frame.info["duration"])
            errors.append(np.abs(np.asarray(frame.convert("RGB"), int) - expected).mean())
    # 256 palette colours per frame: measured mean error 7.6 of 255; a frame out of
    # order or flipped is off by 60 or more.
    assert max(errors) < 12
    # GIF delays are whole centiseconds: 1/3.75 s = 266.7 ms is stored as 270 ms.
    assert delays == [270] * FRAMES
    assert abs(sum(delays) - 1000 * FRAMES / FPS) <= 5 * FRAMES


def test_gif_is_downscaled_to_its_limit(tmp_path):
    encode(tmp_path, loop_frames(2, 1030, 20), fps=6)
    with Image.open(tmp_path / render.GIF) as gif:
        assert gif.size == (1030 // 3, 20 // 3)  # box factor ceil(1030 / 512) = 3


def test_two_encodes_are_byte_identical(loop_dir, tmp_path):
    encode(tmp_path, loop_frames())
    for name in (render.MP4, render.GIF):
        assert (tmp_path / name).read_bytes() == (loop_dir / name).read_bytes()


def test_interrupted_video_leaves_no_file(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with render.LoopVideo(tmp_path, FPS, (WIDTH, HEIGHT)) as loop:
            loop.add(loop_frames(1)[0])
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("size", [(65, 48), (64, 0), (64, 16386)])
def test_bad_size_is_one_line_before_writing(tmp_path, size):
    with pytest.raises(CausticsError, match="even") as error:
        render.LoopVideo(tmp_path, FPS, size)
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_full_disk_is_one_run_failure(tmp_path):
    # /dev/full refuses every write with ENOSPC, as a full disk does.
    with pytest.raises(RunFailure, match="disk full") as error:
        with video.LoopEncoder(Path("/dev/full"), tmp_path / "x.gif", 6, (16, 16)) as loop:
            loop.add(np.zeros((16, 16, 3), np.uint8))
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_encoder_failure_is_one_run_failure(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "CRF", "not-a-number")  # ffmpeg refuses to start
    with pytest.raises(RunFailure, match="ffmpeg could not encode") as error:
        encode(tmp_path, loop_frames(2))
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_write_frame_exr_and_png(tmp_path):
    rng = np.random.default_rng(1)
    linear = (rng.random((6, 10, 3)) * 3).astype(np.float32)
    names, srgb = render.write_frame(tmp_path, 7, linear, exposure=0.8)
    assert names == {"exr": "frame.0007.exr", "png": "frame.0007.png"}
    channels, _ = exr.read_exr(tmp_path / names["exr"], expect=("R", "G", "B"))
    # Stored as float32, so exactly the input.
    np.testing.assert_array_equal(np.stack([channels[c] for c in "RGB"], -1), linear)
    expected = tone.to_png_array(tone.tonemap(linear, 0.8), 8)
    np.testing.assert_array_equal(srgb, expected)
    with Image.open(tmp_path / names["png"]) as image:
        np.testing.assert_array_equal(np.asarray(image), expected)


def test_render_manifest_round_trip(tmp_path):
    with pytest.raises(CausticsError, match="no manifest.json"):
        render.read_render_manifest(tmp_path)
    render.write_render_manifest(tmp_path, {"frames": [0, 1]})
    doc = render.read_render_manifest(tmp_path)
    assert (doc["kind"], doc["version"], doc["frames"]) == (formats.RENDER.name, 1, [0, 1])
