// common.js: what the pages caustics ships share, shipped beside each: the tiles
// export's pages (example.js, three_floor.js) and the web export's page (pool.js).
//
// tilesChecks(fail, redo): the checks of a tiles export's tiles.json that the tiles
// folder's pages share (example.js, three_floor.js), each calling the page's
// fail(message) with the field's path and `redo`, the fix, when the value is not what
// it must be: show, corrupt, field, integer, integers, positive, nonNegative, fileName,
// variants (tiles.json's variants by id: {slot, offset, size}, each map inside the
// atlas), frames (each frame of the loop once, its scales checked, a page's own
// fields read by `more`) and tableRows (table.i32's header texel and variant rows
// against tiles.json).
//
// inflate(parts): a Promise of the bytes of one zlib stream (RFC 1950) given in parts
// (Uint8Arrays), inflated by the browser's DecompressionStream (a PNG's IDAT chunks,
// a KTX2 level supercompressed with ZLIB).
//
// decodePng16(data, width, height, channels): an ArrayBuffer holding a 16-bit grey
// (channels 1) or RGB (3) PNG as caustics writes it (no interlace, every row
// Up-filtered, caustics.formats.unorm16.encode_png) -> a Promise of its samples in a
// Uint16Array, [row][col][channel], row 0 the file's first.  Anything else is refused
// with an Error whose message says why in the words of the Python decoder
// (caustics.formats.unorm16.decode_png), for the caller to prefix with the file's name.
// Chunk CRCs are not checked (Python's decoder checks them): a damaged chunk shows as
// a header, length or inflate error here.
"use strict";

function load(name, type) {
  return new Promise((resolve, reject) => {
    const request = new XMLHttpRequest();
    request.open("GET", name);
    request.responseType = type;
    // A JSON file that does not parse (cut short, edited) arrives as a null response
    // with status 200: say so, not "status 200".
    request.onload = () => !(request.status === 0 || request.status === 200)
      ? reject(new Error(`${name}: status ${request.status}`))
      : request.response !== null ? resolve(request.response)
      : reject(new Error(`${name} is ${type === "json" ? "not valid JSON (cut short?)"
                                                      : "empty"}`));
    request.onerror = () => reject(new Error(`${name} cannot be read (from file://, start the ` +
                                             "browser with --allow-file-access-from-files)"));
    request.send();
  });
}

function tilesChecks(fail, redo) {
  const INT_MAX = 2147483647, FLOAT_MAX = 3.4028234663852886e38;
  const show = value => {
    const text = JSON.stringify(value);
    return text === undefined ? String(value) : text.length <= 40 ? text : text.slice(0, 37) + "...";
  };
  const corrupt = (where, value, what) =>
    fail(`tiles.json is corrupt: ${where} is ${show(value)}, not ${what}; ${redo}`);
  // object[key] of tiles.json, `where` its path there; fail() if it is missing.
  const field = (object, key, where) => {
    if (object === null || typeof object !== "object" || Array.isArray(object) || !(key in object))
      fail(`tiles.json is corrupt: ${where} is missing; ${redo}`);
    return object[key];
  };
  const integer = (value, where, low, high = INT_MAX) => {
    if (!Number.isInteger(value) || value < low || value > high)
      corrupt(where, value, `an integer from ${low} to ${high}`);
    return value;
  };
  const integers = (value, where, count, low = -INT_MAX) => {
    if (!Array.isArray(value) || value.length !== count)
      corrupt(where, value, `a list of ${count} integers`);
    return value.map((v, i) => integer(v, `${where}[${i}]`, low));
  };
  const positive = (value, where) => {
    if (typeof value !== "number" || !(value > 0 && value <= FLOAT_MAX))
      corrupt(where, value, "a positive number");
    return value;
  };
  const nonNegative = (value, where) => {
    if (typeof value !== "number" || !(value >= 0 && value <= FLOAT_MAX))
      corrupt(where, value, "a number >= 0");
    return value;
  };
  // A file of the folder: relative, no "." or ".." part, nothing a URL reads as more.
  const fileName = (value, where) => {
    if (typeof value !== "string" || value === "" || value.startsWith("/")
        || /[\\?#:%\0]/.test(value) || value.split("/").some(p => ["", ".", ".."].includes(p)))
      corrupt(where, value, "a file name inside the folder");
    return value;
  };
  // tiles.json's variants by id, in a width x height atlas, at most `most` of them.
  const variants = (m, width, height, most) => {
    const entries = field(m, "variants", "variants");
    if (!Array.isArray(entries) || entries.length < 1 || entries.length > most)
      corrupt("variants", entries, `a list of 1 to ${most} variants`);
    const byId = [];
    entries.forEach((v, i) => {
      const where = `variants[${i}]`;
      const id = integer(field(v, "id", `${where}.id`), `${where}.id`, 0, entries.length - 1);
      const [x, y] = integers(field(v, "slot_px", `${where}.slot_px`), `${where}.slot_px`, 2, 0);
      const [w, h] = integers(field(v, "map_px", `${where}.map_px`), `${where}.map_px`, 2, 0);
      const offset = integers(field(v, "offset_px", `${where}.offset_px`), `${where}.offset_px`, 2);
      if (x + w > width || y + h > height)
        fail(`tiles.json is corrupt: ${where}'s map does not fit the atlas; ${redo}`);
      if (byId[id]) fail(`tiles.json is corrupt: ${where} repeats variant ${id}; ${redo}`);
      byId[id] = {slot: [x, y], offset, size: [w, h]};
    });
    return byId;
  };
  // Every frame of the loop once, by frame: {loopFrames, scales (a positive number a
  // variant), more (what more(entry, where) returns)}.
  const frames = (m, variantCount, more) => {
    const loopFrames = integer(field(m, "loop_frames", "loop_frames"), "loop_frames", 1);
    const list = field(m, "frames", "frames");
    if (!Array.isArray(list)) corrupt("frames", list, "a list");
    const scales = [], extra = [];
    list.forEach((f, i) => {
      const where = `frames[${i}]`;
      const frame = integer(field(f, "frame", `${where}.frame`), `${where}.frame`, 0,
                            loopFrames - 1);
      if (scales[frame] !== undefined)
        fail(`tiles.json is corrupt: ${where} repeats frame ${frame}; ${redo}`);
      const values = field(f, "scales", `${where}.scales`);
      if (!Array.isArray(values) || values.length !== variantCount)
        corrupt(`${where}.scales`, values, `a list of ${variantCount} numbers`);
      scales[frame] = values.map((s, k) => positive(s, `${where}.scales[${k}]`));
      extra[frame] = more(f, where);
    });
    if (list.length !== loopFrames)
      fail(`tiles.json lists ${list.length} of the loop's ${loopFrames} frames: export them all`);
    return {loopFrames, scales, more: extra};
  };
  // table.i32 (`values`, Int32Array, `shape` rows x texels x 4) against tiles.json:
  // texel 0 of row `rows.header` is `header`, and texel v of rows `rows.slots` and
  // `rows.sizes` variant v's slot and offset, and size (zeros past the last).
  const tableRows = (name, values, shape, rows, header, byId) => {
    const texel = (row, i) => Array.from(values.subarray((row * shape[1] + i) * 4,
                                                         (row * shape[1] + i + 1) * 4));
    if (String(texel(rows.header, 0)) !== String(header))
      fail(`${name}'s header (row ${rows.header}, texel 0) is [${texel(rows.header, 0)}], ` +
           `not tiles.json's (variants, tile_pixels, reach_cells, channels) [${header}]: ${redo}`);
    for (let k = 0; k < shape[1]; k++) {
      const v = byId[k];
      const want = {[rows.slots]: v ? [...v.slot, ...v.offset] : [0, 0, 0, 0],
                    [rows.sizes]: v ? [...v.size, 0, 0] : [0, 0, 0, 0]};
      for (const row of [rows.slots, rows.sizes])
        if (String(texel(row, k)) !== String(want[row]))
          fail(`${name}'s row ${row}, texel ${k} is [${texel(row, k)}], not variant ` +
               `${k}'s [${want[row]}] in tiles.json: ${redo}`);
    }
    return texel;
  };
  return {show, corrupt, field, integer, integers, positive, nonNegative, fileName, variants,
          frames, tableRows};
}

function compileShader(gl, type, source, name) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS))
    throw new Error(`${name} does not compile:\n${gl.getShaderInfoLog(shader)}`);
  return shader;
}

// One zlib stream (RFC 1950), given in parts (Uint8Arrays), inflated by the browser.
async function inflate(parts) {
  const stream = new Blob(parts).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

async function decodePng16(data, width, height, channels) {
  const bytes = new Uint8Array(data), view = new DataView(data);
  const signature = [137, 80, 78, 71, 13, 10, 26, 10];
  if (bytes.length < 8 || signature.some((b, i) => bytes[i] !== b))
    throw new Error("no PNG signature");
  let header = null;
  const idat = [];
  for (let at = 8; at + 8 <= bytes.length;) {
    const length = view.getUint32(at), kind = String.fromCharCode(...bytes.subarray(at + 4, at + 8));
    if (at + 12 + length > bytes.length) throw new Error(`its ${kind} chunk is cut short or damaged`);
    if (kind === "IHDR") header = Array.from(bytes.subarray(at + 8, at + 8 + length));
    if (kind === "IDAT") idat.push(bytes.subarray(at + 8, at + 8 + length));
    at += 12 + length;
  }
  // IHDR: width, height (big-endian uint32), bit depth 16, colour type 0 (grey) or 2
  // (RGB), compression, filter and interlace methods 0.
  const want = [...[width, height].flatMap(v => [v >>> 24, (v >>> 16) & 255, (v >>> 8) & 255,
                                                   v & 255]), 16, channels === 1 ? 0 : 2, 0, 0, 0];
  if (String(header) !== String(want)) throw new Error(`its header is ${JSON.stringify(header)}`);
  let rows;
  try {
    rows = await inflate(idat);
  } catch (error) {
    throw new Error(`its pixels do not inflate: ${error && error.message || error}`);
  }
  const row = width * channels * 2;
  if (rows.length !== height * (row + 1))
    throw new Error(`it holds ${rows.length} bytes of rows, not ${height * (row + 1)}`);
  const samples = new Uint16Array(width * height * channels), above = new Uint8Array(row);
  for (let y = 0; y < height; y++) {
    const start = y * (row + 1);
    if (rows[start] !== 2 && !(y === 0 && rows[start] === 0))
      throw new Error("a row is filtered other than Up");
    // Up adds the row above, byte by byte modulo 256 (above the first row: zeros).
    for (let i = 0; i < row; i++) above[i] = (above[i] + rows[start + 1 + i]) & 255;
    for (let i = 0; i < row; i += 2) samples[(y * row + i) / 2] = above[i] * 256 + above[i + 1];
  }
  return samples;
}

if (typeof module === "object") module.exports = {decodePng16, inflate, tilesChecks};   // node, for the tests
