// example.js: the caustic floor of index.html, drawn with WebGL 2 from this folder.
//
// It reads, beside it: tiles.json, the atlases as raw half floats (atlas.FFFF.f16:
// little-endian, [row][col][channel], row 0 north), the mapping table (table.i32:
// little-endian int32, 20 rows x 256 texels x RGBA) and the shader library
// caustics_mapping.glsl and the view's example_floor.frag, compiled in that order after
// "#version 300 es" and precision lines.
// The view is example_floor.py's exact one: cells rows [row0, row0 + rows), columns
// [col0, col0 + cols) of the tiling `seed`, one canvas pixel per map pixel, every
// cell lit, at `time` seconds, by caustics_irradiance; gray = clamp(irradiance *
// exposure, 0, 1) with exposure = 4 / tiles.json's atlas.png.scale.
// When done, document.title is "ready" (or "error: ..." with the log in <pre>).
"use strict";

const EXPOSURE_PEAKS = 4.0;
const DOMAIN = 16777216;

const VERTEX = `#version 300 es
void main() {
    vec2 corner = vec2(float((gl_VertexID & 1) << 2), float((gl_VertexID & 2) << 1)) - 1.0;
    gl_Position = vec4(corner, 0.0, 1.0);
}
`;

const HEADER = "#version 300 es\nprecision highp float;\nprecision highp int;\n";

const FRAGMENT = "example_floor.frag";  // the view's shader main, as example_floor.py's

function fail(message) {
  document.getElementById("log").textContent = message;
  document.title = "error: " + message.split("\n")[0];
  throw new Error(message);
}

// A file beside this page (XMLHttpRequest: file:// needs --allow-file-access-from-files).
function load(name, type) {
  return new Promise((resolve, reject) => {
    const request = new XMLHttpRequest();
    request.open("GET", name);
    request.responseType = type;
    request.onload = () => (request.status === 0 || request.status === 200) && request.response
      ? resolve(request.response) : reject(new Error(`${name}: status ${request.status}`));
    request.onerror = () => reject(new Error(`${name} cannot be read (from file://, start the ` +
                                             "browser with --allow-file-access-from-files)"));
    request.send();
  });
}

function parameter(query, name, fallback, integer) {
  const text = query.get(name);
  if (text === null) return fallback;
  const value = Number(text);
  if (!Number.isFinite(value) || (integer && !Number.isInteger(value)))
    fail(`${name}=${text} must be ${integer ? "an integer" : "a number"}`);
  return value;
}

function compile(gl, type, source, what) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS))
    fail(`${what} does not compile:\n${gl.getShaderInfoLog(shader)}`);
  return shader;
}

async function main() {
  const query = new URLSearchParams(window.location.search);
  const view = {
    seed: parameter(query, "seed", 0, true), row0: parameter(query, "row0", 0, true),
    col0: parameter(query, "col0", 0, true), rows: parameter(query, "rows", 3, true),
    cols: parameter(query, "cols", 4, true), time: parameter(query, "time", 0, false),
  };
  if (view.seed < 0 || view.seed >= 2 ** 32) fail(`seed=${view.seed} must be 0 to 2^32-1`);
  if (view.rows < 1 || view.cols < 1) fail("rows and cols must be at least 1");
  if (view.row0 < -DOMAIN || view.row0 + view.rows > DOMAIN || view.col0 < -DOMAIN
      || view.col0 + view.cols > DOMAIN) fail("the view leaves the tiling's +-2^24 cells");

  const manifest = await load("tiles.json", "json");
  if (!manifest || manifest.kind !== "caustics-tiles") fail("tiles.json is not a tiles export");
  if (!manifest.mapping) fail("this export has no mapping table: bake with --corners star");
  const frames = manifest.frames.slice().sort((a, b) => a.frame - b.frame);
  if (frames.length !== manifest.loop_frames) fail("export every frame of the loop");
  const [width, height] = manifest.atlas.size_px;
  const channels = manifest.channels.length;
  const px = manifest.tile_pixels;

  const canvas = document.getElementById("floor");
  canvas.width = view.cols * px;
  canvas.height = view.rows * px;
  const gl = canvas.getContext("webgl2", {antialias: false, preserveDrawingBuffer: true});
  if (!gl) fail("this browser has no WebGL 2");
  if (Math.max(canvas.width, canvas.height) > gl.getParameter(gl.MAX_VIEWPORT_DIMS)[0])
    fail("the view is larger than the browser draws: fewer rows or cols");

  const [library, fragment, table, ...layers] = await Promise.all([
    load(manifest.mapping.library, "text"), load(FRAGMENT, "text"),
    load(manifest.mapping.table_i32, "arraybuffer"),
    ...frames.map(f => load(f.atlas_f16, "arraybuffer"))]);

  // The atlas: one layer per frame, half floats uploaded as they are (R16F or RGB16F).
  const atlas = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0);
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, atlas);
  const [internal, format] = channels === 1 ? [gl.R16F, gl.RED] : [gl.RGB16F, gl.RGB];
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  gl.texStorage3D(gl.TEXTURE_2D_ARRAY, 1, internal, width, height, frames.length);
  layers.forEach((data, f) => {
    if (data.byteLength !== width * height * channels * 2) fail(`${frames[f].atlas_f16}: size`);
    gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, f, width, height, 1, format, gl.HALF_FLOAT,
                     new Uint16Array(data));
  });
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER])
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, p, gl.NEAREST);

  // caustics_table: RGBA32I, 256 x 20, row 0 first, as table.i32 holds it.
  const [rows, texels] = manifest.mapping.table_shape;
  if (table.byteLength !== rows * texels * 16) fail(`${manifest.mapping.table_i32}: size`);
  gl.activeTexture(gl.TEXTURE1);
  gl.bindTexture(gl.TEXTURE_2D, gl.createTexture());
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32I, texels, rows, 0, gl.RGBA_INTEGER, gl.INT,
                new Int32Array(table));
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER])
    gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);

  const program = gl.createProgram();
  gl.attachShader(program, compile(gl, gl.VERTEX_SHADER, VERTEX, "the vertex shader"));
  gl.attachShader(program, compile(gl, gl.FRAGMENT_SHADER, HEADER + library + fragment,
                                   manifest.mapping.library));
  gl.linkProgram(program);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS))
    fail(`the program does not link:\n${gl.getProgramInfoLog(program)}`);
  gl.useProgram(program);
  const uniform = (name, set, ...values) => {
    const at = gl.getUniformLocation(program, name);
    if (at !== null) gl[set](at, ...values);
  };
  uniform("caustics_atlas", "uniform1i", 0);
  uniform("caustics_table", "uniform1i", 1);
  uniform("caustics_seed", "uniform1ui", view.seed);
  uniform("caustics_frames", "uniform1i", frames.length);
  uniform("caustics_loop_seconds", "uniform1f", manifest.loop_seconds);
  uniform("caustics_cells", "uniform4i", -DOMAIN, -DOMAIN, DOMAIN, DOMAIN);
  uniform("u_first_cell", "uniform2i", view.col0, view.row0);
  uniform("u_height", "uniform1i", canvas.height);
  uniform("u_time", "uniform1f", view.time);
  uniform("u_exposure", "uniform1f", EXPOSURE_PEAKS / manifest.atlas.png.scale);
  uniform("u_scale", "uniform1f", 1.0);
  uniform("u_floor", "uniform2i", view.cols, view.rows);

  gl.viewport(0, 0, canvas.width, canvas.height);
  gl.bindVertexArray(gl.createVertexArray());
  gl.drawArrays(gl.TRIANGLES, 0, 3);
  const error = gl.getError();
  if (error !== gl.NO_ERROR) fail(`WebGL error ${error} while drawing`);
  gl.finish();
  document.title = "ready";
}

main().catch(error => {
  if (!document.title.startsWith("error")) fail(String(error && error.message || error));
});
