// example.js: the caustic floor of index.html, drawn with WebGL 2 from this folder.
//
// It reads, beside it: tiles.json, each frame's atlas (a unorm16 export's 16-bit PNGs,
// atlas.FFFF.png, decoded by common.js and uploaded as R16F / RGB16F of
// sample / 65535 with each slot's scale in caustics_scales; a float export's raw half
// floats, atlas.FFFF.f16: little-endian, [row][col][channel], row 0 north), the
// mapping table (table.i32:
// little-endian int32, 20 rows x 256 texels x RGBA) and the shader library
// caustics_mapping.glsl and the view's example_floor.frag, compiled in that order after
// "#version 300 es" and precision lines.
// The view is example_floor.py's exact one: cells rows [row0, row0 + rows), columns
// [col0, col0 + cols) of the tiling `seed`, one canvas pixel per map pixel, every
// cell lit, at `time` seconds, by caustics_irradiance; gray = clamp(irradiance *
// exposure, 0, 1) with exposure = EXPOSURE_PEAKS / tiles.json's atlas.peak.
// It checks them all before drawing (checkManifest, checkFiles), as example_floor.py
// does, and refuses a folder it cannot draw right.
// When done, document.title is "ready" (or "error: ..." with the log in <pre>).
"use strict";

// BEGIN GENERATED tiles_js
// from caustics.formats.shipped (python -m caustics.gl.generated rewrites this block)
const KIND = "caustics-tiles";  // tiles.json's kind
const VERSION = 5;  // the tiles.json version this reads, and no other
const ENCODINGS = ["unorm16", "float"];  // atlas.encoding: 16-bit PNGs, raw half floats
const UNORM16 = 65535;  // the PNG sample that stands for its slot's scale
const EXPOSURE_PEAKS = 4.0;  // exposure = this / the loop's peak irradiance
const DOMAIN = 16777216;  // cells each way from the origin (the library's domain)
const MAX_SIDE = 16384;  // pixels: the largest framebuffer side asked for
const MAX_REACH = 2;  // cells a map may reach beyond its own
const TABLE_SHAPE = [20, 256, 4];  // caustics_table: rows, texels a row, RGBA32I
const ROW_SLOTS = 17;  // texel v: (slot x, slot y, offset x, offset y)
const ROW_SIZES = 18;  // texel v: (map width, map height, 0, 0)
const ROW_HEADER = 19;  // texel 0: (variants, pixels per tile, reach, channels)
// END GENERATED tiles_js
// caustics_table is TABLE_SHAPE; the rows ROW_* are checked against tiles.json (texel v
// of a variant row is variant v's).
const REDO = "export the tiles again (caustics export tiles --out DIR)";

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

// --- The folder, checked before any WebGL work ------------------------------------
// Nothing in it is trusted: tiles.json's kind and version must be this page's, every
// field it reads of its type and range, every raw file of the size tiles.json's
// shapes give, and the table's header and variant rows must say what tiles.json says.

// common.js's tiles.json checks (loaded before this file), failing through fail().
const {show, corrupt, field, integer, integers, positive, fileName, variants: checkVariants,
       frames: checkFrames, tableRows} = tilesChecks(fail, REDO);

// tiles.json's fields the page reads, checked (the rules example_floor.py checks):
// {width, height, channels, encoding, px, reach, loopSeconds, peak, variants (by id),
// atlases and scales (by frame), table, library}.
function checkManifest(m) {
  if (m === null || typeof m !== "object" || m.kind !== KIND)
    fail("tiles.json is not a tiles export");
  if (m.version !== VERSION)
    fail(`tiles.json is version ${show(m.version)}, and this page reads version ${VERSION}: ` +
         `open the index.html exported with it, or ${REDO}`);
  if (!m.mapping) fail("this export has no mapping table: bake with --corners star");
  const atlas = field(m, "atlas", "atlas"), mapping = field(m, "mapping", "mapping");
  const channels = field(m, "channels", "channels");
  if (!["[\"Y\"]", "[\"R\",\"G\",\"B\"]"].includes(JSON.stringify(channels)))
    corrupt("channels", channels, "[\"Y\"] or [\"R\", \"G\", \"B\"]");
  const shape = field(mapping, "table_shape", "mapping.table_shape");
  if (JSON.stringify(shape) !== JSON.stringify(TABLE_SHAPE))
    corrupt("mapping.table_shape", shape, JSON.stringify(TABLE_SHAPE));
  const [width, height] = integers(field(atlas, "size_px", "atlas.size_px"), "atlas.size_px",
                                   2, 1);
  const variants = checkVariants(m, width, height, TABLE_SHAPE[1]);
  const encoding = field(atlas, "encoding", "atlas.encoding");
  if (encoding === "compressed")  // BC4/EAC blocks: an engine's set, see three.html
    fail("this folder holds the compressed (KTX2, DDS) set, which this page does not read: " +
         "open three.html, or export with caustics export tiles --encoding unorm16");
  if (!ENCODINGS.includes(encoding)) corrupt("atlas.encoding", encoding, show(ENCODINGS));
  const {scales, more: atlases} = checkFrames(m, variants.length, (f, where) =>
    fileName(field(f, "atlas", `${where}.atlas`), `${where}.atlas`));
  return {
    width, height, channels: channels.length, encoding, variants, atlases, scales,
    px: integer(field(m, "tile_pixels", "tile_pixels"), "tile_pixels", 1, MAX_SIDE),
    reach: integer(field(m, "reach_cells", "reach_cells"), "reach_cells", 0, MAX_REACH),
    loopSeconds: positive(field(m, "loop_seconds", "loop_seconds"), "loop_seconds"),
    peak: positive(field(atlas, "peak", "atlas.peak"), "atlas.peak"),
    table: fileName(field(mapping, "table_i32", "mapping.table_i32"), "mapping.table_i32"),
    library: fileName(field(mapping, "library", "mapping.library"), "mapping.library"),
  };
}

// The files against tiles.json: each raw file's byte length, the table's header texel
// and variant rows, the library's text.
function checkFiles(tiles, library, table, layers) {
  const bytes = (name, data, expected, what) => {
    if (data.byteLength !== expected)
      fail(`${name} is ${data.byteLength} bytes, not the ${expected} of ${what}: ${REDO}`);
  };
  if (tiles.encoding === "float")
    layers.forEach((data, f) => bytes(tiles.atlases[f], data, tiles.width * tiles.height *
      tiles.channels * 2, `a ${tiles.width}x${tiles.height} atlas of ${tiles.channels} half floats`));
  bytes(tiles.table, table, TABLE_SHAPE[0] * TABLE_SHAPE[1] * 16, "20 x 256 RGBA32I texels");
  tableRows(tiles.table, new Int32Array(table), TABLE_SHAPE,
            {header: ROW_HEADER, slots: ROW_SLOTS, sizes: ROW_SIZES},
            [tiles.variants.length, tiles.px, tiles.reach, tiles.channels], tiles.variants);
  if (!library.includes("caustics_irradiance"))
    fail(`${tiles.library} has no caustics_irradiance: it is not the file this page ` +
         `needs; ${REDO}`);
}

// A unorm16 atlas: its samples (common.js's decodePng16, loaded before this file) / 65535
// in a Float32Array, [row][col][channel].
async function atlasLayer(name, data, tiles) {
  let samples;
  try {
    samples = await decodePng16(data, tiles.width, tiles.height, tiles.channels);
  } catch (error) {
    fail(`${name} is not a ${tiles.width}x${tiles.height} 16-bit PNG of ${tiles.channels} ` +
         `channels (${error.message}): ${REDO}`);
  }
  return Float32Array.from(samples, s => s / UNORM16);
}

// A file beside this page (XMLHttpRequest: file:// needs --allow-file-access-from-files).
function parameter(query, name, fallback, integer) {
  const text = query.get(name);
  if (text === null) return fallback;
  const value = Number(text);
  if (!Number.isFinite(value) || (integer && !Number.isInteger(value)))
    fail(`${name}=${text} must be ${integer ? "an integer" : "a number"}`);
  return value;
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

  const tiles = checkManifest(await load("tiles.json", "json"));
  const [library, fragment, table, ...layers] = await Promise.all([
    load(tiles.library, "text"), load(FRAGMENT, "text"), load(tiles.table, "arraybuffer"),
    ...tiles.atlases.map(name => load(name, "arraybuffer"))]);
  checkFiles(tiles, library, table, layers);
  const {width, height, channels, px} = tiles;

  const canvas = document.getElementById("floor");
  canvas.width = view.cols * px;
  canvas.height = view.rows * px;
  const gl = canvas.getContext("webgl2", {antialias: false, preserveDrawingBuffer: true});
  if (!gl) fail("this browser has no WebGL 2");
  if (Math.max(canvas.width, canvas.height) > gl.getParameter(gl.MAX_VIEWPORT_DIMS)[0])
    fail("the view is larger than the browser draws: fewer rows or cols");

  // The atlas: one layer per frame, R16F or RGB16F (WebGL 2 has no 16-bit unsigned
  // normalised format without EXT_texture_norm16): a float export's half floats as they
  // are, a unorm16 export's samples / 65535 (rounded to half floats: 2^-11 relative).
  const atlas = gl.createTexture();
  gl.activeTexture(gl.TEXTURE0);
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, atlas);
  const [internal, format] = channels === 1 ? [gl.R16F, gl.RED] : [gl.RGB16F, gl.RGB];
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  gl.texStorage3D(gl.TEXTURE_2D_ARRAY, 1, internal, width, height, layers.length);
  for (let f = 0; f < layers.length; f++) {
    if (tiles.encoding === "unorm16")
      gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, f, width, height, 1, format, gl.FLOAT,
                       await atlasLayer(tiles.atlases[f], layers[f], tiles));
    else
      gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, f, width, height, 1, format, gl.HALF_FLOAT,
                       new Uint16Array(layers[f]));
  }
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER])
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, p, gl.NEAREST);

  // caustics_scales: R32F, variants x frames, texel (v, f) = frames[f].scales[v].
  gl.activeTexture(gl.TEXTURE2);
  gl.bindTexture(gl.TEXTURE_2D, gl.createTexture());
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.R32F, tiles.variants.length, layers.length, 0, gl.RED,
                gl.FLOAT, new Float32Array(tiles.scales.flat()));
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER])
    gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);

  // caustics_table: RGBA32I, 256 x 20, row 0 first, as table.i32 holds it.
  const [rows, texels] = TABLE_SHAPE;
  gl.activeTexture(gl.TEXTURE1);
  gl.bindTexture(gl.TEXTURE_2D, gl.createTexture());
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32I, texels, rows, 0, gl.RGBA_INTEGER, gl.INT,
                new Int32Array(table));
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER])
    gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);

  const program = gl.createProgram();
  gl.attachShader(program, compileShader(gl, gl.VERTEX_SHADER, VERTEX, "the vertex shader"));
  gl.attachShader(program, compileShader(gl, gl.FRAGMENT_SHADER, HEADER + library + fragment,
                                         tiles.library));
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
  uniform("caustics_scales", "uniform1i", 2);
  uniform("caustics_seed", "uniform1ui", view.seed);
  uniform("caustics_frames", "uniform1i", layers.length);
  uniform("caustics_loop_seconds", "uniform1f", tiles.loopSeconds);
  uniform("caustics_cells", "uniform4i", -DOMAIN, -DOMAIN, DOMAIN, DOMAIN);
  uniform("u_first_cell", "uniform2i", view.col0, view.row0);
  uniform("u_height", "uniform1i", canvas.height);
  uniform("u_time", "uniform1f", view.time);
  uniform("u_exposure", "uniform1f", EXPOSURE_PEAKS / tiles.peak);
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
