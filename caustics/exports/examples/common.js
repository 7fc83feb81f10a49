// common.js: the 16-bit PNGs caustics writes, decoded; shared by the tiles export's
// example page (example.js) and the web export's page (pool.js), and shipped beside each.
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

if (typeof module === "object") module.exports = {decodePng16, inflate};   // node, for the tests
