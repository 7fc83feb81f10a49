"""The pages' JavaScript, run by node, against the Python it restates: pool.js's camera
(the web export's page) against caustics.scenes.camera.Camera over many views, and
common.js (the 16-bit PNG decoder of both pages) against
caustics.formats.unorm16.decode_png, on the same inputs."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess

import numpy as np
import pytest

from caustics.exports.tiles import EXAMPLES_DIR
from caustics.exports.web import PAGE_DIR
from caustics.formats import unorm16
from caustics.formats.tiles import COMMON_JS
from caustics.io import png
from caustics.scenes.camera import MAX_FOV, Camera

from .test_example import _unfiltered  # the same samples, every row Sub-filtered

# float32 (Camera's matrices) against float64 (the page's), relative to each matrix's
# largest entry: float32 rounds to 6e-8, a few roundings deep.
RELATIVE = 1e-6
VIEWS = 200

# Runs pool.js in a context of its own with the browser's globals stubbed: its main()
# waits forever on a manifest that never loads, and its camera functions are called
# on the views read from stdin.
_CAMERA = """
const fs = require("fs"), vm = require("vm");
const input = JSON.parse(fs.readFileSync(0, "utf8"));
const context = vm.createContext({
  console: {error() {}, log() {}}, URLSearchParams,
  document: {title: "", getElementById: () => ({})},
  window: {addEventListener() {}, location: {search: ""}},
  XMLHttpRequest: class { open() {} send() {} }});
vm.runInContext(fs.readFileSync(input.page, "utf8"), context);
const run = vm.runInContext(`views => views.map(v => {
  const matrix = viewProjection(v.camera, v.aspect, v.near, v.far);
  const orbit = new Orbit(v.camera, {min_eye_z: -1e9, max_distance: 1e9}).camera();
  return {view: viewMatrix(v.camera),
          projection: projectionMatrix(v.camera.fov_deg, v.aspect, v.near, v.far),
          viewProjection: matrix, inverse: invert(matrix), orbitEye: orbit.eye};
})`, context);
process.stdout.write(JSON.stringify(run(input.views)));
"""

# common.js's decodePng16 on each base64 PNG of stdin: its samples, or its error.
_DECODE = """
const fs = require("fs");
const input = JSON.parse(fs.readFileSync(0, "utf8"));
const {decodePng16} = require(input.module);
(async () => {
  const out = [];
  for (const c of input.cases) {
    const bytes = Buffer.from(c.png, "base64");
    const data = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.length);
    try {
      out.push({samples: Array.from(await decodePng16(data, c.width, c.height, c.channels))});
    } catch (error) {
      out.push({error: error.message});
    }
  }
  process.stdout.write(JSON.stringify(out));
})();
"""


def _node(script: str, payload: object) -> object:
    """``script`` run by node with ``payload`` as JSON on stdin; its stdout's JSON."""
    node = shutil.which("node")
    assert node, "node is missing: run ./scripts/test.sh (apt-get install -y nodejs)"
    done = subprocess.run([node, "-e", script], input=json.dumps(payload),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _views(rng: np.random.Generator) -> list[dict]:
    """VIEWS cameras and pictures: random eyes and targets within 50 m, fields of view
    up to MAX_FOV, aspects 0.2 to 5; one in ten looking straight (or within 1e-10 rad
    of straight) up or down, where the picture's up turns north."""
    views = []
    for k in range(VIEWS):
        eye = rng.uniform(-50, 50, 3)
        target = rng.uniform(-50, 50, 3)
        if k % 10 == 0:
            target = eye + [rng.choice([0, 1e-10]), 0, rng.choice([-1, 1]) * rng.uniform(1, 30)]
        near = float(rng.uniform(0.01, 1))
        views.append({"camera": {"eye": eye.tolist(), "target": target.tolist(),
                                 "fov_deg": float(rng.uniform(1, MAX_FOV))},
                      "aspect": float(rng.uniform(0.2, 5)), "near": near,
                      "far": float(near * rng.uniform(10, 1e4))})
    return views


def _close(ours: list[float], theirs: np.ndarray) -> bool:
    """The page's column-major matrix (rows of the reshape are GL's columns, Camera's
    rows for row vectors) equals ``theirs`` to RELATIVE of its largest entry."""
    ours = np.array(ours, dtype=np.float64).reshape(4, 4)
    theirs = np.asarray(theirs, dtype=np.float64)
    return bool(np.abs(ours - theirs).max() <= RELATIVE * np.abs(theirs).max())


def test_the_pages_camera_is_cameras_over_many_views():
    """pool.js's view, projection and world -> clip matrices are Camera.view(),
    Camera.projection() and their product, its inverse is the product's, and its orbit
    gives back the preset's eye, over VIEWS random views."""
    views = _views(np.random.default_rng(7))
    results = _node(_CAMERA, {"page": str(PAGE_DIR / "pool.js"), "views": views})
    assert len(results) == VIEWS
    for view, got in zip(views, results, strict=True):
        camera = Camera(tuple(view["camera"]["eye"]), tuple(view["camera"]["target"]),
                        view["camera"]["fov_deg"])
        matrix = camera.view().astype(np.float64)
        projection = camera.projection(view["aspect"], view["near"], view["far"])
        assert _close(got["view"], matrix), view
        assert _close(got["projection"], projection), view
        assert _close(got["viewProjection"], matrix @ projection.astype(np.float64)), view
        # The inverse of the page's own matrix (perspectives are ill-conditioned: float32
        # input would say more about the condition than about the inversion).
        inverse = np.linalg.inv(np.array(got["viewProjection"]).reshape(4, 4))
        assert _close(got["inverse"], inverse), view
        np.testing.assert_allclose(got["orbitEye"], view["camera"]["eye"], atol=1e-9)


@pytest.fixture(scope="module")
def decoded() -> list[tuple[dict, dict]]:
    """Each case (a PNG, the size and channels asked) with common.js's answer."""
    rng = np.random.default_rng(3)
    cases = []
    for width, height, channels in ((1, 1, 1), (7, 3, 1), (5, 9, 3), (64, 40, 1), (33, 17, 3)):
        shape = (height, width) if channels == 1 else (height, width, 3)
        image = rng.integers(0, 65536, shape, dtype=np.uint16)
        image[0, 0] = 65535
        cases.append((png.encode_png(image, 16, colour="linear"), width, height, channels))
    good = cases[3][0]
    cases += [(good[:-20], 64, 40, 1), (b"GIF89a" + good[6:], 64, 40, 1),
              (good, 64, 41, 1), (good, 64, 40, 3), (_unfiltered(good), 64, 40, 1)]
    payload = [{"png": base64.b64encode(data).decode(), "width": w, "height": h,
                "channels": c} for data, w, h, c in cases]
    answers = _node(_DECODE, {"module": str(EXAMPLES_DIR / COMMON_JS), "cases": payload})
    return [({"data": data, "width": w, "height": h, "channels": c}, answer)
            for (data, w, h, c), answer in zip(cases, answers, strict=True)]


def test_the_pages_png_decoder_is_the_packages(decoded):
    """common.js decodes what caustics writes to the samples decode_png gives, and
    refuses what decode_png refuses, in the same words (its header shown otherwise)."""
    for case, answer in decoded:
        try:
            expected = unorm16.decode_png(case["data"], case["width"], case["height"],
                                          case["channels"])
        except ValueError as exc:
            assert "error" in answer, case
            words = str(exc).split(" (")[0] if "header" not in str(exc) else "its header is"
            assert answer["error"].startswith(words), (answer, str(exc))
            continue
        assert "samples" in answer, answer
        np.testing.assert_array_equal(np.array(answer["samples"], np.uint16), expected.ravel())
    assert sum("error" in a for _, a in decoded) == 5



_LOOP = _CAMERA.split("const run = ")[0] + """
process.stdout.write(JSON.stringify(input.cases.map(c => vm.runInContext(
  `loopFrame(${c[0]}, ${c[1]}, ${c[2]})`, context))));
"""


def test_the_playing_loop_never_asks_for_frame_minus_one():
    """The reported failure: the page's first tick, its timestamp a little before the
    loop's start, asked for frame -1 and ended in "Cannot read properties of
    undefined".  Frames are those of the elapsed time, wrapped, and 0 before it."""
    cases = [(-16.7, 15, 32), (-1e-9, 16, 4), (0, 16, 4), (999.9, 16, 32), (1000, 16, 32),
             (2000, 16, 32), (3e7, 15, 32)]
    frames = _node(_LOOP, {"page": str(PAGE_DIR / "pool.js"), "cases": cases})
    assert frames == [0, 0, 0, 15, 16, 0, int(3e7 * 15 / 1000) % 32]
