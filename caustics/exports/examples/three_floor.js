// three_floor.js: three.html's caustic floor, drawn with three.js 0.187.0 from this
// compressed tiles export, the way an engine would use the set.
//
// It reads, beside it: tiles.json (version 5, encoding "compressed"), one of the atlas
// sets tiles.json's `sets` lists (a KTX2 2D array texture, layer f frame f, BC4 or EAC
// R11 blocks of sqrt(irradiance / scale), mip levels, zstd), table.i32 (caustics_table:
// little-endian int32, 20 rows x 256 texels x RGBA) and caustics_mapping.glsl, the
// lookup library, which the fragment shader includes as it is; common.js (three.html
// loads it first) checks tiles.json as it does for example.js.  Uniforms, as
// caustics_mapping.glsl names them:
//   caustics_atlas   the KTX2 set (three's KTX2Loader), a CompressedArrayTexture
//   caustics_table   table.i32 as an RGBA32I DataTexture, 256 x 20
//   caustics_scales  R32F DataTexture, texel (v, f) = frames[f].scales[v]
//   caustics_means   RGBA32F DataTexture, texel (v, f) = (frames[f].means[v][0], 0, 0, 0)
//   caustics_seed, caustics_frames (loop_frames), caustics_loop_seconds,
//   caustics_cells   the floor, (0, 0, cols, rows): cells beyond it add no light
// The floor is the plane y = 0 of three's world: cell (col, row) covers x in
// [col, col + 1] * tile_size (east) and z in [row, row + 1] * tile_size (south: row 0
// is the north edge), so a fragment's cell and frac are its world (x, z) / tile_size.
// The colour is clamp(irradiance * exposure, 0, 1), exposure = EXPOSURE_PEAKS /
// tiles.json's atlas.peak (example.js's), with three's tone mapping off and no transfer
// curve: the value is the canvas's (sRGB) 8-bit level, as example.js writes it.
//
// KTX2Loader (three 0.187.0) reads vkFormats 139 (BC4 UNORM) and 153 (EAC R11 UNORM)
// raw, without the Basis transcoder, and decodes zstd; for a raw format it ignores the
// layer count (new CompressedTexture(mipmaps, width, height)), so the levels it returns
// hold every layer and are re-wrapped here as a CompressedArrayTexture.  Its file is
// checked first (header against tiles.json, level lengths, the set's checksum), then
// what KTX2Loader returns (format, levels, each level's bytes).
import * as THREE from "three";
import { KTX2Loader } from "three/addons/loaders/KTX2Loader.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

// The numbers shared with caustics (tests/test_three.py checks them against
// caustics.formats.tiles, caustics.formats.shipped and caustics.core.shared).
const KIND = "caustics-tiles";     // tiles.json's kind
const VERSION = 5;                 // the tiles.json version this reads, and no other
const ENCODING = "compressed";     // atlas.encoding: the KTX2 sets
const TRANSFER = "sqrt";           // atlas.transfer: irradiance = value^2 * scale
const TRANSFER_SQRT = 1;           // the table's code for it (row 19, texel 2)
const EXPOSURE_PEAKS = 4.0;        // exposure = this / the loop's peak irradiance
const DOMAIN = 16777216;           // cells each way from the origin (the library's domain)
const MAX_SIDE = 16384;            // pixels: the largest check canvas side
const TABLE_SHAPE = [20, 256, 4];  // caustics_table: rows, texels a row, RGBA32I
const ROW_SLOTS = 17;              // texel v: (slot x, slot y, offset x, offset y)
const ROW_SIZES = 18;              // texel v: (map width, map height, 0, 0)
const ROW_HEADER = 19;             // texel 0: (variants, pixels per tile, reach, channels)
const REDO = "export the tiles again (caustics export tiles --out DIR)";

// The two codecs of a compressed export: the WebGL extension that decodes each, its
// vkFormat in the KTX2 file and the format KTX2Loader gives it; 8 bytes a 4x4 block.
const CODECS = {
  bc4: {name: "BC4", extension: "EXT_texture_compression_rgtc", vkFormat: 139,
        format: THREE.RED_RGTC1_Format},
  eac_r11: {name: "EAC R11", extension: "WEBGL_compressed_texture_etc", vkFormat: 153,
            format: THREE.R11_EAC_Format},
};
const BLOCK_BYTES = 8;
const KTX2_ID = [0xab, 0x4b, 0x54, 0x58, 0x20, 0x32, 0x30, 0xbb, 0x0d, 0x0a, 0x1a, 0x0a];
const ZSTD = 2, NO_SUPERCOMPRESSION = 0;

class Refused extends Error {}

function fail(message) {
  document.getElementById("log").textContent = message;
  document.title = "error: " + message.split("\n")[0];
  throw new Refused(message);
}

// --- the folder, checked before any WebGL work -------------------------------------

async function load(name, type) {
  let response;
  try {
    response = await fetch(name);
  } catch (error) {
    fail(`${name} cannot be read (${error.message}): serve this folder over HTTP`);
  }
  if (!response.ok) fail(`${name}: status ${response.status}`);
  const data = await response.arrayBuffer();
  if (type === "arraybuffer") return data;
  let text;
  try {
    text = new TextDecoder("utf-8", {fatal: true}).decode(data);
  } catch {
    fail(`${name} is not UTF-8: ${REDO}`);
  }
  if (type === "text") return text;
  try {
    return JSON.parse(text);
  } catch {
    fail(`${name} is not valid JSON (cut short?): ${REDO}`);
  }
}

// common.js's tiles.json checks (three.html loads it before this module).
if (typeof tilesChecks !== "function")
  fail("common.js did not load: it must be beside three.html (export the tiles again)");
const {show, corrupt, field, integer, integers, positive, nonNegative, fileName,
       variants: checkVariants, frames: checkFrames, tableRows} = tilesChecks(fail, REDO);

// tiles.json's fields this page reads, checked.
function checkManifest(m) {
  if (m === null || typeof m !== "object" || m.kind !== KIND)
    fail("tiles.json is not a tiles export (kind caustics-tiles)");
  if (m.version !== VERSION)
    fail(`tiles.json is version ${show(m.version)}, and this page reads version ${VERSION}: ` +
         `open the three.html exported with it, or ${REDO}`);
  const atlas = field(m, "atlas", "atlas");
  const encoding = field(atlas, "encoding", "atlas.encoding");
  if (encoding !== ENCODING)
    fail(`tiles.json's atlas.encoding is ${show(encoding)}: this page draws the compressed ` +
         "sets (caustics export tiles without --budget full or --encoding)");
  if (!m.mapping) fail("this export has no mapping table: bake with --corners star");
  const mapping = field(m, "mapping", "mapping");
  const transfer = field(atlas, "transfer", "atlas.transfer");
  if (transfer !== TRANSFER) corrupt("atlas.transfer", transfer, show(TRANSFER));
  const channels = field(m, "channels", "channels");
  if (JSON.stringify(channels) !== "[\"Y\"]") corrupt("channels", channels, "[\"Y\"]");
  const shape = field(mapping, "table_shape", "mapping.table_shape");
  if (JSON.stringify(shape) !== JSON.stringify(TABLE_SHAPE))
    corrupt("mapping.table_shape", shape, JSON.stringify(TABLE_SHAPE));
  const [width, height] = integers(field(atlas, "size_px", "atlas.size_px"), "atlas.size_px",
                                   2, 1);
  const levels = integer(field(atlas, "levels", "atlas.levels"), "atlas.levels", 1,
                         1 + Math.floor(Math.log2(Math.max(width, height))));
  const variants = checkVariants(m, width, height, TABLE_SHAPE[1]);
  const {loopFrames, scales, more: means} = checkFrames(m, variants.length, (f, where) => {
    const light = field(f, "means", `${where}.means`);
    if (!Array.isArray(light) || light.length !== variants.length)
      corrupt(`${where}.means`, light, `a list of ${variants.length} [mean]s`);
    return light.map((v, k) => {
      if (!Array.isArray(v) || v.length !== 1) corrupt(`${where}.means[${k}]`, v, "[a number]");
      return nonNegative(v[0], `${where}.means[${k}][0]`);
    });
  });
  const sets = field(m, "sets", "sets");
  if (!Array.isArray(sets)) corrupt("sets", sets, "a list");
  const files = {};
  sets.forEach((s, i) => {
    const codec = field(s, "codec", `sets[${i}].codec`);
    if (field(s, "container", `sets[${i}].container`) !== "ktx2" || !(codec in CODECS)) return;
    const checksum = field(s, "checksum", `sets[${i}].checksum`);
    if (typeof checksum !== "string" || !/^[0-9a-f]{32}$/.test(checksum))
      corrupt(`sets[${i}].checksum`, checksum, "32 hex digits");
    files[codec] = {file: fileName(field(s, "file", `sets[${i}].file`), `sets[${i}].file`),
                    checksum};
  });
  return {
    width, height, levels, variants, scales, means, loopFrames, files,
    px: integer(field(m, "tile_pixels", "tile_pixels"), "tile_pixels", 1, MAX_SIDE),
    reach: integer(field(m, "reach_cells", "reach_cells"), "reach_cells", 0, 2),
    tileSize: positive(field(m, "tile_size", "tile_size"), "tile_size"),
    loopSeconds: positive(field(m, "loop_seconds", "loop_seconds"), "loop_seconds"),
    peak: positive(field(atlas, "peak", "atlas.peak"), "atlas.peak"),
    table: fileName(field(mapping, "table_i32", "mapping.table_i32"), "mapping.table_i32"),
    library: fileName(field(mapping, "library", "mapping.library"), "mapping.library"),
  };
}

// table.i32 and the library against tiles.json: the table's length, header texels and
// variant rows (as example.js checks them), the library's functions.
function checkTable(tiles, table, library) {
  const expected = TABLE_SHAPE[0] * TABLE_SHAPE[1] * 16;
  if (table.byteLength !== expected)
    fail(`${tiles.table} is ${table.byteLength} bytes, not the ${expected} of 20 x 256 ` +
         `RGBA32I texels: ${REDO}`);
  const texel = tableRows(tiles.table, new Int32Array(table), TABLE_SHAPE,
                          {header: ROW_HEADER, slots: ROW_SLOTS, sizes: ROW_SIZES},
                          [tiles.variants.length, tiles.px, tiles.reach, 1], tiles.variants);
  if (texel(ROW_HEADER, 2)[0] !== TRANSFER_SQRT)
    fail(`${tiles.table}'s transfer (row ${ROW_HEADER}, texel 2) is ` +
         `${texel(ROW_HEADER, 2)[0]}, not tiles.json's sqrt (${TRANSFER_SQRT}): ${REDO}`);
  for (const name of ["caustics_irradiance(", "caustics_irradiance_filtered("])
    if (!library.includes(name))
      fail(`${tiles.library} has no ${name.slice(0, -1)}: it is not the file this page ` +
           `needs; ${REDO}`);
}

// The bytes of level `level` of the atlas: 4x4 blocks of 8 bytes, every layer.
function levelBytes(tiles, level) {
  const blocks = side => Math.ceil(Math.max(1, side >> level) / 4);
  return blocks(tiles.width) * blocks(tiles.height) * BLOCK_BYTES * tiles.loopFrames;
}

// The KTX2 file's header and level index against tiles.json, before KTX2Loader reads
// it: identifier, vkFormat, size, layers, faces, levels, supercompression, and every
// level inside the file with the length the atlas's blocks take.
function checkKtx2(name, data, tiles, codec) {
  const bytes = new Uint8Array(data), view = new DataView(data);
  if (bytes.length < 80 || KTX2_ID.some((b, i) => bytes[i] !== b))
    fail(`${name} is not a KTX2 file (${bytes.length} bytes, no KTX 20 identifier): ${REDO}`);
  const u32 = at => view.getUint32(at, true);
  const u64 = at => view.getUint32(at, true) + view.getUint32(at + 4, true) * 2 ** 32;
  const [vkFormat, width, height, depth, layers, faces, levels, scheme] =
    [12, 20, 24, 28, 32, 36, 40, 44].map(u32);
  if (vkFormat !== codec.vkFormat)
    fail(`${name} holds vkFormat ${vkFormat}, not ${codec.vkFormat} (${codec.name}): ${REDO}`);
  if (width !== tiles.width || height !== tiles.height || depth !== 0 || faces !== 1)
    fail(`${name} is ${width}x${height} (depth ${depth}, ${faces} faces), not tiles.json's ` +
         `${tiles.width}x${tiles.height} 2D atlas: ${REDO}`);
  if (layers !== tiles.loopFrames)
    fail(`${name} has ${layers} layers, not one for each of tiles.json's ` +
         `${tiles.loopFrames} loop frames: ${REDO}`);
  if (levels !== tiles.levels)
    fail(`${name} has ${levels} mip levels, not tiles.json's ${tiles.levels}: ${REDO}`);
  if (scheme !== ZSTD && scheme !== NO_SUPERCOMPRESSION)
    fail(`${name} is supercompressed with scheme ${scheme}, not zstd (2) or none: ${REDO}`);
  if (bytes.length < 80 + 24 * levels) fail(`${name} is cut short (its level index): ${REDO}`);
  for (let level = 0; level < levels; level++) {
    const at = 80 + 24 * level, want = levelBytes(tiles, level);
    const [offset, length, raw] = [u64(at), u64(at + 8), u64(at + 16)];
    if (offset + length > bytes.length)
      fail(`${name} is cut short: level ${level} ends at byte ${offset + length} of ` +
           `${bytes.length}: ${REDO}`);
    if (raw !== want || (scheme === NO_SUPERCOMPRESSION && length !== want))
      fail(`${name}'s level ${level} is ${raw} bytes, not the ${want} of ` +
           `${tiles.loopFrames} layers of ${codec.name} blocks: ${REDO}`);
  }
}

// tiles.json's checksum of a set: SHA-256 of the file's bytes and of every frame's scales
// (float64, little-endian, in frame order), its first 32 hex digits
// (caustics.formats.tiles_sets.file_checksum).  crypto.subtle exists on http://localhost
// and https; elsewhere the check is skipped (the header and level checks still hold).
async function checkChecksum(name, data, tiles, checksum) {
  if (!(globalThis.crypto && crypto.subtle)) return;
  const scales = new Float64Array(tiles.scales.flat());
  const bytes = new Uint8Array(data.byteLength + scales.byteLength);
  bytes.set(new Uint8Array(data), 0);
  const view = new DataView(bytes.buffer, data.byteLength);
  scales.forEach((s, i) => view.setFloat64(8 * i, s, true));
  const digest = new Uint8Array(await crypto.subtle.digest("SHA-256", bytes));
  const hex = Array.from(digest, b => b.toString(16).padStart(2, "0")).join("").slice(0, 32);
  if (hex !== checksum)
    fail(`${name} and its frames' scales are not the set tiles.json records (their ` +
         `checksum differs): ${REDO}`);
}

// The atlas, read by KTX2Loader, checked and re-wrapped as the array it is.
async function loadAtlas(renderer, tiles, codecKey) {
  const codec = CODECS[codecKey], name = tiles.files[codecKey].file;
  const data = await load(name, "arraybuffer");
  checkKtx2(name, data, tiles, codec);
  await checkChecksum(name, data, tiles, tiles.files[codecKey].checksum);
  const loader = new KTX2Loader().detectSupport(renderer);
  let texture;
  try {
    texture = await new Promise((resolve, reject) => loader.parse(data, resolve, reject));
  } catch (error) {
    fail(`${name} cannot be read by KTX2Loader (${error && error.message || error}): ${REDO}`);
  }
  if (!texture.isCompressedTexture || texture.format !== codec.format)
    fail(`KTX2Loader read ${name} as format ${texture.format}, not ${codec.name}`);
  const mipmaps = texture.mipmaps;
  if (mipmaps.length !== tiles.levels)
    fail(`KTX2Loader read ${mipmaps.length} levels of ${name}, not ${tiles.levels}`);
  mipmaps.forEach((m, level) => {
    const want = levelBytes(tiles, level);
    if (m.data.byteLength !== want || m.width !== Math.max(1, tiles.width >> level)
        || m.height !== Math.max(1, tiles.height >> level))
      fail(`${name}'s level ${level} decodes to ${m.data.byteLength} bytes of ` +
           `${m.width}x${m.height}, not ${want}: it is damaged; ${REDO}`);
  });
  const atlas = new THREE.CompressedArrayTexture(
    mipmaps.map(m => ({data: m.data, width: m.width, height: m.height})),
    tiles.width, tiles.height, tiles.loopFrames, codec.format, THREE.UnsignedByteType);
  atlas.minFilter = THREE.LinearMipmapLinearFilter;  // the filtered lookup's; texelFetch
  atlas.magFilter = THREE.LinearFilter;              // ignores them
  atlas.generateMipmaps = false;
  atlas.colorSpace = THREE.NoColorSpace;
  atlas.needsUpdate = true;
  texture.dispose();
  return atlas;
}

function dataTexture(values, width, height, format, type, internal) {
  const texture = new THREE.DataTexture(values, width, height, format, type);
  texture.internalFormat = internal;
  texture.minFilter = texture.magFilter = THREE.NearestFilter;
  texture.generateMipmaps = false;
  texture.needsUpdate = true;
  return texture;
}

// --- the view --------------------------------------------------------------------

const VERTEX = `
uniform float u_tile_size;
out vec2 v_cells;  // the floor position in cells: x east, y south of the floor's NW corner
void main() {
    vec4 world = modelMatrix * vec4(position, 1.0);
    v_cells = world.xz / u_tile_size;
    gl_Position = projectionMatrix * viewMatrix * world;
}
`;

// After the library: CAUSTICS_CHECK (check=1) defined, the exact lookup; else the
// filtered one, with the floor position's screen derivatives in map pixels.
const FRAGMENT = `
uniform float u_time;       // s
uniform float u_exposure;
in vec2 v_cells;
layout(location = 0) out highp vec4 floor_colour;
void main() {
    ivec2 cell = ivec2(floor(v_cells));
    vec2 frac = v_cells - floor(v_cells);
#ifdef CAUSTICS_CHECK
    vec3 irradiance = caustics_irradiance(cell, frac, u_time);
#else
    float tile_px = float(texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0).y);
    vec2 at = v_cells * tile_px;
    vec3 irradiance = caustics_irradiance_filtered(cell, frac, u_time, dFdx(at), dFdy(at));
#endif
    floor_colour = vec4(clamp(irradiance * u_exposure, 0.0, 1.0), 1.0);
}
`;

function parameter(query, name, fallback, integral) {
  const text = query.get(name);
  if (text === null) return fallback;
  const value = Number(text);
  if (text.trim() === "" || !Number.isFinite(value) || (integral && !Number.isInteger(value)))
    fail(`${name}=${text} must be ${integral ? "an integer" : "a finite number"}`);
  return value;
}

function readView() {
  const query = new URLSearchParams(window.location.search);
  const cells = query.get("cells") ?? "12x8";
  const found = /^(\d+)x(\d+)$/.exec(cells);
  if (!found) fail(`cells=${cells} must be COLSxROWS, as 12x8`);
  const [cols, rows] = [Number(found[1]), Number(found[2])];
  if (cols < 1 || rows < 1 || cols > DOMAIN || rows > DOMAIN)
    fail(`cells=${cells} must be 1 to ${DOMAIN} cells each way`);
  const seed = parameter(query, "seed", 1, true);
  if (seed < 0 || seed >= 2 ** 32) fail(`seed=${seed} must be 0 to 2^32-1`);
  const check = query.get("check") ?? "0";
  if (!["0", "1"].includes(check)) fail(`check=${check} must be 0 or 1`);
  const codec = query.get("codec");
  if (codec !== null && !(codec in CODECS)) fail(`codec=${codec} must be bc4 or eac_r11`);
  const exposure = parameter(query, "exposure", null, false);
  if (exposure !== null && !(exposure > 0)) fail(`exposure=${exposure} must be positive`);
  return {cols, rows, seed, check: check === "1", codec, exposure,
          time: parameter(query, "time", 0, false)};
}

// The codec asked for, or the first this browser decodes (BC4, then EAC R11).
function chooseCodec(renderer, tiles, asked) {
  const offered = key => renderer.extensions.has(CODECS[key].extension);
  if (asked !== null) {
    if (!offered(asked))
      fail(`codec=${asked}: this browser does not offer ${CODECS[asked].extension}`);
    if (!tiles.files[asked])
      fail(`tiles.json's sets have no KTX2 ${CODECS[asked].name} set: ${REDO}`);
    return asked;
  }
  const key = ["bc4", "eac_r11"].find(offered);
  if (key === undefined) fail("this browser decodes neither BC4 nor EAC R11 textures");
  if (!tiles.files[key]) fail(`tiles.json's sets have no KTX2 ${CODECS[key].name} set: ${REDO}`);
  return key;
}

async function main() {
  const view = readView();
  const tiles = checkManifest(await load("tiles.json", "json"));
  const [library, table] = await Promise.all([load(tiles.library, "text"),
                                              load(tiles.table, "arraybuffer")]);
  checkTable(tiles, table, library);

  const width = view.check ? view.cols * tiles.px : window.innerWidth;
  const height = view.check ? view.rows * tiles.px : window.innerHeight;
  if (view.check && Math.max(width, height) > MAX_SIDE)
    fail(`the check view is ${width}x${height} pixels, more than ${MAX_SIDE}: fewer cells`);
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({antialias: !view.check,
                                        preserveDrawingBuffer: view.check});
  } catch (error) {
    fail(`this browser has no WebGL 2 (${error && error.message || error})`);
  }
  const gl = renderer.getContext();
  if (view.check && Math.max(width, height) > gl.getParameter(gl.MAX_VIEWPORT_DIMS)[0])
    fail("the check view is larger than the browser draws: fewer cells");
  renderer.setPixelRatio(view.check ? 1 : window.devicePixelRatio);
  renderer.setSize(width, height);
  renderer.toneMapping = THREE.NoToneMapping;
  renderer.outputColorSpace = THREE.SRGBColorSpace;  // the ShaderMaterial writes as it is
  let shaderError = null;
  renderer.debug.onShaderError = (context, program, vertex, fragment) => {
    shaderError = context.getShaderInfoLog(fragment) || context.getShaderInfoLog(vertex) ||
                  context.getProgramInfoLog(program);
  };
  document.body.appendChild(renderer.domElement);

  const codec = chooseCodec(renderer, tiles, view.codec);
  const atlas = await loadAtlas(renderer, tiles, codec);
  const variants = tiles.variants.length, frames = tiles.loopFrames;
  const scales = new Float32Array(tiles.scales.flat());        // [frame][variant]
  const means = new Float32Array(variants * frames * 4);
  tiles.means.forEach((list, f) => list.forEach((m, v) => { means[(f * variants + v) * 4] = m; }));
  const exposure = view.exposure ?? EXPOSURE_PEAKS / tiles.peak;
  const uniforms = {
    caustics_atlas: {value: atlas},
    caustics_table: {value: dataTexture(new Int32Array(table), TABLE_SHAPE[1], TABLE_SHAPE[0],
                                        THREE.RGBAIntegerFormat, THREE.IntType, "RGBA32I")},
    caustics_scales: {value: dataTexture(scales, variants, frames, THREE.RedFormat,
                                         THREE.FloatType, "R32F")},
    caustics_means: {value: dataTexture(means, variants, frames, THREE.RGBAFormat,
                                        THREE.FloatType, "RGBA32F")},
    caustics_seed: {value: view.seed},
    caustics_frames: {value: frames},
    caustics_loop_seconds: {value: tiles.loopSeconds},
    caustics_cells: {value: new THREE.Vector4(0, 0, view.cols, view.rows)},
    u_tile_size: {value: tiles.tileSize},
    u_time: {value: view.time},
    u_exposure: {value: exposure},
  };
  const material = new THREE.ShaderMaterial({
    glslVersion: THREE.GLSL3, uniforms, vertexShader: VERTEX,
    fragmentShader: library + "\n" + FRAGMENT, defines: view.check ? {CAUSTICS_CHECK: 1} : {},
  });
  // The floor: cells [0, cols) x [0, rows), its north-west corner at the origin.
  const [sizeX, sizeZ] = [view.cols * tiles.tileSize, view.rows * tiles.tileSize];
  const floor = new THREE.Mesh(new THREE.PlaneGeometry(sizeX, sizeZ), material);
  floor.rotation.x = -Math.PI / 2;                 // the plane's +y becomes north (-z)
  floor.position.set(sizeX / 2, 0, sizeZ / 2);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x000000);
  scene.add(floor);

  let camera;
  if (view.check) {
    // Top down, x east to the right and north (-z) up: camera y is world -z, so the
    // frustum's bottom is the floor's south edge, -rows * tile_size.
    camera = new THREE.OrthographicCamera(0, sizeX, 0, -sizeZ, 0.1, 10);
    camera.position.set(0, 1, 0);
    camera.up.set(0, 0, -1);
    camera.lookAt(0, 0, 0);
  } else {
    camera = new THREE.PerspectiveCamera(45, width / height, 0.01 * tiles.tileSize,
                                         1000 * Math.max(sizeX, sizeZ));
    camera.position.set(sizeX / 2, 0.8 * Math.max(sizeX, sizeZ), sizeZ * 1.1);
    const controls = new OrbitControls(camera, renderer.domElement);
    controls.target.set(sizeX / 2, 0, sizeZ / 2);
    controls.maxPolarAngle = Math.PI / 2 - 0.02;   // stay above the floor
    controls.update();
    window.addEventListener("resize", () => {
      camera.aspect = window.innerWidth / window.innerHeight;
      camera.updateProjectionMatrix();
      renderer.setSize(window.innerWidth, window.innerHeight);
    });
  }

  const draw = () => {
    renderer.render(scene, camera);
    if (shaderError !== null)
      fail(`${tiles.library} with three_floor.js's shader does not compile:\n${shaderError}`);
    const error = gl.getError();
    if (error !== gl.NO_ERROR) fail(`WebGL error ${error} while drawing`);
  };
  draw();
  gl.finish();
  document.title = "ready";
  if (view.check) return;
  const start = performance.now();
  renderer.setAnimationLoop(() => {
    uniforms.u_time.value = view.time + (performance.now() - start) / 1000;
    try {
      draw();
    } catch (error) {
      renderer.setAnimationLoop(null);
      if (!(error instanceof Refused)) fail(String(error && error.message || error));
    }
  });
}

main().catch(error => {
  if (!(error instanceof Refused)) fail(String(error && error.message || error));
});
