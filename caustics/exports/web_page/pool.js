// pool.js: the pool scene of index.html, drawn with WebGL 2 from this folder.
//
// Everything it draws is named by manifest.json (caustics.formats.web): the passes in
// draw order, each with its GLSL ES 3.00 shaders (the files `caustics render pool`
// compiles), its uniforms (name, GLSL type, values), its textures and its triangles.
// The page knows no number of the scene: it sets each uniform by name, checked against
// the type the linked program reports, binds each sampler to its texture, and
// computes only what follows from its camera (VIEW: the matrices, the eye, the
// target's size); what changes with the frame is given per frame.  The passes but the last draw into a float target
// of supersample x the picture's pixels a side (EXT_color_buffer_float); the last
// averages each block and tone-maps it onto the canvas.
// Textures: 16-bit PNGs (every row Up-filtered, as caustics writes them) decoded by
// common.js to sample / 65535 * scale + offset and uploaded as half floats (2^-11 relative); raw
// .f32 / .i32 files as they are; a block-compressed atlas (ktx2) from the KTX2 file of the
// first codec the browser decodes (BC4, else EAC R11), its levels inflated by the browser
// (ZLIB) and uploaded as blocks.  A texture with a file per frame is uploaded for the picture's frame.
// Query: ?view=fig7|fig8&frame=N&size=WxH (CSS pixels)&orbit=DEG (the view turned about
// its target, counter-clockwise seen from above)&codec=bc4|eac_r11 (the compressed atlas's
// codec, instead of the first the browser decodes): a view or frame given is shown paused.  When the first picture is drawn document.title is "ready"; on any failure
// (and on any error reported to the console) it is "error: ..." with the log in <pre>.
"use strict";

// BEGIN GENERATED web_js
// from caustics.formats.shipped (python -m caustics.gl.generated rewrites this block)
const KIND = "caustics-web";  // manifest.json's kind
const VERSION = 2;  // the manifest version this page reads, and no other
const UNORM16 = 65535;  // a 16-bit PNG's sample that stands for its scale
const VIEW = ["view_projection", "inverse_view_projection", "eye", "viewport"];  // what the page computes from its camera
const RAYS = "rays";  // the texture name of the supersampled float target
const CODECS = {"bc4": {"vk_format": 139, "gl_format": 36283, "extension": "EXT_texture_compression_rgtc", "block_bytes": 8}, "eac_r11": {"vk_format": 153, "gl_format": 37488, "extension": "WEBGL_compressed_texture_etc", "block_bytes": 8}};  // a ktx2 texture's codecs: KTX2 vkFormat, WebGL format and extension, 4x4 block bytes
const KTX2_ID = [171, 75, 84, 88, 32, 50, 48, 187, 13, 10, 26, 10];  // a KTX 2.0 file's first 12 bytes
const KTX2_ZLIB = 3;  // supercompressionScheme ZLIB, the page's
// END GENERATED web_js
const MAX_PIXEL_RATIO = 2;   // canvas pixels per CSS pixel, at most (phones have 3)
const ORBIT_RADIANS_PER_PIXEL = 0.005;
const ZOOM_PER_WHEEL_PIXEL = 0.001;

const errors = [];
const consoleError = console.error.bind(console);

function fail(message) {
  if (!errors.length) consoleError("caustics: " + message);   // for a browser's log too
  errors.push(message);
  document.getElementById("log").textContent = errors.join("\n");
  document.title = "error: " + errors[0].split("\n")[0];
  throw new Error(message);
}

// Errors reported anywhere (a WebGL warning goes to the console, an uncaught
// exception to onerror) fail the page: a test reads them from the title and <pre>.
console.error = (...args) => {
  consoleError(...args);
  try { fail(args.map(String).join(" ")); } catch (e) { /* reported */ }
};
window.addEventListener("error", event => {
  if (!errors.length) try { fail(String(event.message)); } catch (e) { /* reported */ }
});

// --- Files ---------------------------------------------------------------------------

// A file beside this page (XMLHttpRequest: file:// needs --allow-file-access-from-files).
// value's IEEE 754 half float bits, rounded to nearest (WebGL's HALF_FLOAT upload).
const single = new Float32Array(1), singleBits = new Uint32Array(single.buffer);
function halfBits(value) {
  single[0] = value;
  const x = singleBits[0], sign = (x >>> 16) & 0x8000, e = ((x >>> 23) & 255) - 112;
  const m = x & 0x7fffff;
  if (e >= 31) return sign | 0x7c00;
  if (e <= 0) return e < -10 ? sign : sign | ((((m | 0x800000) >> (1 - e)) + 0x1000) >> 13);
  return sign | ((e << 10) + ((m + 0x1000) >> 13));   // a carry moves up the exponent
}

// A texture file's values as the texture takes them: png16 as half floats (sample /
// 65535 * scale + offset; grey broadcast to RGB, alpha 1), raw files as they are.
async function texels(texture, file, data) {
  const [width, height] = texture.size;
  if (texture.encoding === "i32") return new Int32Array(data);
  if (texture.encoding === "f32") return new Float32Array(data);
  let samples;
  try {   // common.js's, loaded before this file
    samples = await decodePng16(data, width, height, texture.channels);
  } catch (error) {
    fail(`${file.file} is not a ${width}x${height} 16-bit PNG of ${texture.channels} channels ` +
         `(${error.message})`);
  }
  const out = new Uint16Array(width * height * texture.components);
  const c = texture.channels, k = texture.components, one = halfBits(1.0);
  const scale = file.scale / UNORM16;
  for (let p = 0; p < width * height; p++) {
    for (let i = 0; i < k; i++) {
      out[p * k + i] = i === 3 && c < 4 ? one
        : halfBits(samples[p * c + Math.min(i, c - 1)] * scale + file.offset);
    }
  }
  return out;
}

// --- WebGL ---------------------------------------------------------------------------

// GLSL type names of the active uniforms WebGL reports.
function glslTypes(gl) {
  const names = {FLOAT: "float", FLOAT_VEC2: "vec2", FLOAT_VEC3: "vec3", FLOAT_VEC4: "vec4",
                 INT: "int", INT_VEC2: "ivec2", INT_VEC3: "ivec3", INT_VEC4: "ivec4",
                 UNSIGNED_INT: "uint", UNSIGNED_INT_VEC2: "uvec2", BOOL: "bool",
                 FLOAT_MAT3: "mat3", FLOAT_MAT4: "mat4", SAMPLER_2D: "sampler2D",
                 SAMPLER_2D_ARRAY: "sampler2DArray", INT_SAMPLER_2D: "isampler2D"};
  return new Map(Object.entries(names).map(([k, v]) => [gl[k], v]));
}

// The setter of a uniform of GLSL type `type` ("vec3", "float[4]").
function setter(gl, type) {
  const base = type.replace(/\[\d+\]$/, "");
  const table = {float: "uniform1fv", vec2: "uniform2fv", vec3: "uniform3fv", vec4: "uniform4fv",
                 int: "uniform1iv", ivec2: "uniform2iv", ivec3: "uniform3iv", ivec4: "uniform4iv",
                 bool: "uniform1iv", uint: "uniform1uiv", uvec2: "uniform2uiv"};
  if (base === "mat4") return (at, v) => gl.uniformMatrix4fv(at, false, new Float32Array(v));
  if (base === "mat3") return (at, v) => gl.uniformMatrix3fv(at, false, new Float32Array(v));
  const sampler = /sampler/.test(base);   // a texture unit
  const name = sampler ? "uniform1iv" : table[base];
  if (!name) fail(`a uniform of type ${type} is not one this page sets`);
  const array = sampler || base.startsWith("i") || base === "bool" ? Int32Array
    : base.startsWith("u") ? Uint32Array : Float32Array;
  return (at, v) => gl[name](at, new array(v));
}

class Pass {
  constructor(gl, spec, sources, types) {
    this.gl = gl;
    this.spec = spec;
    const program = gl.createProgram();
    gl.attachShader(program, compileShader(gl, gl.VERTEX_SHADER, sources[spec.vertex],
                                           spec.vertex));
    gl.attachShader(program, compileShader(gl, gl.FRAGMENT_SHADER, sources[spec.fragment],
                                           spec.fragment));
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS))
      fail(`pass ${spec.name} does not link:\n${gl.getProgramInfoLog(program)}`);
    this.program = program;
    // The linked program's uniforms, "name" for "name[0]": every one must be given.
    this.active = new Map();
    for (let i = 0; i < gl.getProgramParameter(program, gl.ACTIVE_UNIFORMS); i++) {
      const info = gl.getActiveUniform(program, i);
      this.active.set(info.name.replace(/\[0\]$/, ""), types.get(info.type));
    }
    const given = [...Object.keys(spec.uniforms), ...Object.keys(spec.view),
                   ...Object.keys(spec.samplers), ...(spec.frame || [])];
    for (const name of this.active.keys())
      if (!given.includes(name))
        fail(`pass ${spec.name}'s shaders have a uniform ${name} that manifest.json does not ` +
             "set: export the page again with this caustics");
  }

  // Set a uniform by name, its GLSL type checked against the program's.
  set(name, uniform) {
    const gl = this.gl;
    const base = uniform.type.replace(/\[\d+\]$/, "");
    if (!this.active.has(name))
      fail(`pass ${this.spec.name} has no uniform ${name}: the page and its shaders disagree`);
    if (this.active.get(name) !== base)
      fail(`pass ${this.spec.name}'s uniform ${name} is ${this.active.get(name)}, not ${base}`);
    gl.useProgram(this.program);
    setter(gl, uniform.type)(gl.getUniformLocation(this.program, name), uniform.value);
  }
}

// A ktx2 texture's KTX2 file (caustics.formats.ktx2, every level a ZLIB stream) checked
// against the manifest, each level inflated by the browser and uploaded as the
// codec's blocks into the texture bound to TEXTURE_2D_ARRAY.
async function uploadBlocks(gl, spec, file, data, codecName) {
  const codec = CODECS[codecName], [width, height] = spec.size;
  const bytes = new Uint8Array(data), view = new DataView(data);
  const bad = why => fail(`${file} ${why}: export the page again (caustics export web)`);
  if (bytes.length < 80 || KTX2_ID.some((b, i) => bytes[i] !== b)) bad("is not a KTX2 file");
  const u32 = at => view.getUint32(at, true);
  const u64 = at => u32(at) + u32(at + 4) * 2 ** 32;
  const [vkFormat, w, h, depth, layers, faces, levels, scheme] =
    [12, 20, 24, 28, 32, 36, 40, 44].map(u32);
  if (vkFormat !== codec.vk_format)
    bad(`holds vkFormat ${vkFormat}, not ${codec.vk_format} (${codecName})`);
  if (w !== width || h !== height || depth !== 0 || faces !== 1 || layers !== spec.layers)
    bad(`is ${w}x${h}, ${layers} layers (depth ${depth}, ${faces} faces), not the ` +
        `manifest's ${width}x${height}, ${spec.layers} layers`);
  if (levels !== spec.levels) bad(`has ${levels} mip levels, not the manifest's ${spec.levels}`);
  if (scheme !== KTX2_ZLIB) bad(`is supercompressed with scheme ${scheme}, not ZLIB (${KTX2_ZLIB})`);
  if (bytes.length < 80 + 24 * levels) bad("is cut short (its level index)");
  const target = gl.TEXTURE_2D_ARRAY;
  gl.texStorage3D(target, levels, codec.gl_format, width, height, layers);
  for (let k = 0; k < levels; k++) {
    const at = 80 + 24 * k, [offset, length, raw] = [u64(at), u64(at + 8), u64(at + 16)];
    const side = [Math.max(1, width >> k), Math.max(1, height >> k)];
    const want = Math.ceil(side[0] / 4) * Math.ceil(side[1] / 4) * codec.block_bytes * layers;
    if (offset + length > bytes.length)
      bad(`is cut short: level ${k} ends at byte ${offset + length} of ${bytes.length}`);
    if (raw !== want)
      bad(`has a level ${k} of ${raw} bytes, not the ${want} of ${layers} layers of ` +
          `${side[0]}x${side[1]} ${codecName} blocks`);
    let blocks;
    try {   // common.js's
      blocks = await inflate([bytes.subarray(offset, offset + length)]);
    } catch (error) {
      bad(`has a level ${k} that does not inflate (${error && error.message || error})`);
    }
    if (blocks.length !== want) bad(`has a level ${k} that inflates to ${blocks.length} bytes, not ${want}`);
    gl.compressedTexSubImage3D(target, k, 0, 0, 0, side[0], side[1], layers, codec.gl_format,
                               blocks);
  }
}

// The codec of ktx2 texture `name` the page loads: the first of the manifest's that
// this browser's WebGL 2 decodes, or the one ?codec= names.
function chooseCodec(gl, name, spec, asked) {
  const offered = spec.codecs.filter(c => gl.getExtension(CODECS[c].extension));
  if (asked !== null) {
    if (!spec.codecs.includes(asked))
      fail(`codec=${asked} must be one of ${spec.codecs.join(", ")}`);
    if (!offered.includes(asked))
      fail(`this browser's WebGL 2 does not decode ${asked} (no ${CODECS[asked].extension}): ` +
           "leave codec= out");
    return asked;
  }
  if (!offered.length)
    fail(`this browser's WebGL 2 decodes none of ${spec.codecs.join(", ")} (` +
         `${spec.codecs.map(c => CODECS[c].extension).join(", ")}), which ${name} holds: ` +
         "export the page from a tiles set of --encoding unorm16");
  return offered[0];
}

// A texture of the manifest: WebGL object, format, and (per frame) the frames' texels;
// a ktx2 texture's `files` hold only its codec's file.
async function makeTexture(gl, name, spec, files, anisotropic, codec) {
  const [width, height] = spec.size;
  const halves = {1: [gl.R16F, gl.RED], 3: [gl.RGB16F, gl.RGB], 4: [gl.RGBA16F, gl.RGBA]};
  const formats = {
    png16: [...halves[spec.components], gl.HALF_FLOAT],
    f32: spec.components === 1 ? [gl.R32F, gl.RED, gl.FLOAT] : [gl.RGBA32F, gl.RGBA, gl.FLOAT],
    i32: spec.components === 1 ? [gl.R32I, gl.RED_INTEGER, gl.INT]
      : [gl.RGBA32I, gl.RGBA_INTEGER, gl.INT]};
  const target = spec.layers ? gl.TEXTURE_2D_ARRAY : gl.TEXTURE_2D;
  const texture = gl.createTexture();
  gl.bindTexture(target, texture);
  if (spec.encoding === "ktx2") {
    await uploadBlocks(gl, spec, spec.files[spec.codecs.indexOf(codec)].file, files[0], codec);
    files[0] = null;
    return finish(gl, name, spec, target, texture, anisotropic, null, () => {});
  }
  const [internal, format, type] = formats[spec.encoding];
  const levels = spec.filter === "mipmap" ? Math.floor(Math.log2(Math.max(width, height))) + 1 : 1;
  if (spec.layers) gl.texStorage3D(target, levels, internal, width, height, spec.layers);
  else gl.texStorage2D(target, levels, internal, width, height);
  const upload = data => {
    gl.bindTexture(target, texture);
    gl.texSubImage2D(target, 0, 0, 0, width, height, format, type, data);
    if (levels > 1) gl.generateMipmap(target);
  };
  // A layer is decoded, uploaded and let go, one at a time (a loop's atlases decoded
  // at once would not fit a phone); a frame's texels are kept for when it is shown.
  const values = [];
  for (const [i, file] of spec.files.entries()) {
    const data = await texels(spec, file, files[i]);
    files[i] = null;
    if (spec.layers) {
      gl.bindTexture(target, texture);
      gl.texSubImage3D(target, 0, 0, 0, i, width, height, 1, format, type, data);
    } else if (spec.per_frame) {
      values.push(data);
    } else {
      upload(data);
    }
  }
  if (spec.layers && levels > 1) gl.generateMipmap(target);
  return finish(gl, name, spec, target, texture, anisotropic, values, upload);
}

// A texture's filtering and wrapping as its spec says, and how a pass binds it.
function finish(gl, name, spec, target, texture, anisotropic, values, upload) {
  gl.bindTexture(target, texture);
  const linear = spec.filter === "nearest" ? gl.NEAREST : gl.LINEAR;
  gl.texParameteri(target, gl.TEXTURE_MIN_FILTER,
                   spec.filter === "mipmap" ? gl.LINEAR_MIPMAP_LINEAR : linear);
  gl.texParameteri(target, gl.TEXTURE_MAG_FILTER, linear);
  const wrap = spec.wrap === "repeat" ? gl.REPEAT : gl.CLAMP_TO_EDGE;
  gl.texParameteri(target, gl.TEXTURE_WRAP_S, wrap);
  gl.texParameteri(target, gl.TEXTURE_WRAP_T, wrap);
  if (anisotropic && spec.anisotropy > 1)
    gl.texParameterf(target, anisotropic.TEXTURE_MAX_ANISOTROPY_EXT,
                     Math.min(spec.anisotropy,
                              gl.getParameter(anisotropic.MAX_TEXTURE_MAX_ANISOTROPY_EXT)));
  let shown = -1;
  return {
    target, texture, name,
    // Bind it to `unit`, for the picture's frame.
    use(unit, frame) {
      gl.activeTexture(gl.TEXTURE0 + unit);   // first: upload() binds on the active unit
      if (spec.per_frame && frame !== shown) {
        upload(values[frame]);
        shown = frame;
      }
      gl.bindTexture(target, texture);
    },
  };
}

// --- The camera (caustics.scenes.camera.Camera: look-at with world z up) ----------------

function sub(a, b) { return a.map((v, i) => v - b[i]); }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function unit(a) { const n = Math.hypot(...a); return a.map(v => v / n); }

// A camera's world -> camera matrix, column-major (GL's column vectors): Camera.view,
// its up z, or north when it looks (almost) straight up or down.
// The loop's frame ``elapsedMs`` after frame 0 was shown.  The first animation tick's
// timestamp may precede that moment (it is the frame's, taken before performance.now()
// was read): a negative time is frame 0, never frame -1.
function loopFrame(elapsedMs, fps, frames) {
  return Math.floor(Math.max(0, elapsedMs) * fps / 1000) % frames;
}

function viewMatrix(camera) {
  const forward = unit(sub(camera.target, camera.eye));
  const up = Math.abs(forward[2]) > 1 - 1e-9 ? [0, 1, 0] : [0, 0, 1];
  const side = unit(cross(forward, up)), top = cross(side, forward);
  return [side[0], top[0], -forward[0], 0, side[1], top[1], -forward[1], 0,
          side[2], top[2], -forward[2], 0,
          -dot(side, camera.eye), -dot(top, camera.eye), dot(forward, camera.eye), 1];
}

// Camera.projection: a perspective of vertical field `fovDeg` degrees, aspect = width /
// height, near and far clip distances (m); column-major.
function projectionMatrix(fovDeg, aspect, near, far) {
  const f = 1 / Math.tan(fovDeg * Math.PI / 360);
  return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), -1,
          0, 0, 2 * far * near / (near - far), 0];
}

// The world -> clip matrix of a camera, column-major.
function viewProjection(camera, aspect, near, far) {
  return multiply(projectionMatrix(camera.fov_deg, aspect, near, far), viewMatrix(camera));
}

function multiply(a, b) {  // column-major 4x4: a b
  const out = new Array(16).fill(0);
  for (let c = 0; c < 4; c++)
    for (let r = 0; r < 4; r++)
      for (let k = 0; k < 4; k++) out[c * 4 + r] += a[k * 4 + r] * b[c * 4 + k];
  return out;
}

function invert(m) {  // a 4x4 matrix's inverse (cofactors), column-major in and out
  const inv = new Array(16);
  const [a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23, a30, a31, a32, a33] = m;
  const b00 = a00 * a11 - a01 * a10, b01 = a00 * a12 - a02 * a10, b02 = a00 * a13 - a03 * a10;
  const b03 = a01 * a12 - a02 * a11, b04 = a01 * a13 - a03 * a11, b05 = a02 * a13 - a03 * a12;
  const b06 = a20 * a31 - a21 * a30, b07 = a20 * a32 - a22 * a30, b08 = a20 * a33 - a23 * a30;
  const b09 = a21 * a32 - a22 * a31, b10 = a21 * a33 - a23 * a31, b11 = a22 * a33 - a23 * a32;
  const det = b00 * b11 - b01 * b10 + b02 * b09 + b03 * b08 - b04 * b07 + b05 * b06;
  const s = 1 / det;
  inv[0] = (a11 * b11 - a12 * b10 + a13 * b09) * s;
  inv[1] = (a02 * b10 - a01 * b11 - a03 * b09) * s;
  inv[2] = (a31 * b05 - a32 * b04 + a33 * b03) * s;
  inv[3] = (a22 * b04 - a21 * b05 - a23 * b03) * s;
  inv[4] = (a12 * b08 - a10 * b11 - a13 * b07) * s;
  inv[5] = (a00 * b11 - a02 * b08 + a03 * b07) * s;
  inv[6] = (a32 * b02 - a30 * b05 - a33 * b01) * s;
  inv[7] = (a20 * b05 - a22 * b02 + a23 * b01) * s;
  inv[8] = (a10 * b10 - a11 * b08 + a13 * b06) * s;
  inv[9] = (a01 * b08 - a00 * b10 - a03 * b06) * s;
  inv[10] = (a30 * b04 - a31 * b02 + a33 * b00) * s;
  inv[11] = (a21 * b02 - a20 * b04 - a23 * b00) * s;
  inv[12] = (a11 * b07 - a10 * b09 - a12 * b06) * s;
  inv[13] = (a00 * b09 - a01 * b07 + a02 * b06) * s;
  inv[14] = (a31 * b01 - a30 * b03 - a32 * b00) * s;
  inv[15] = (a20 * b03 - a21 * b01 + a22 * b00) * s;
  return inv;
}

// The orbit about a preset's target: its distance and two angles, kept by the manifest's
// limits (the eye above the deck, within max_distance).
class Orbit {
  constructor(view, limits) {
    this.target = view.target;
    this.fov_deg = view.fov_deg;
    this.limits = limits;
    const d = sub(view.eye, view.target);
    this.distance = Math.hypot(...d);
    this.azimuth = Math.atan2(d[1], d[0]);
    this.elevation = Math.asin(d[2] / this.distance);
  }

  camera() {
    const c = Math.cos(this.elevation);
    const d = [c * Math.cos(this.azimuth), c * Math.sin(this.azimuth), Math.sin(this.elevation)];
    return {eye: this.target.map((v, i) => v + this.distance * d[i]), target: this.target,
            fov_deg: this.fov_deg};
  }

  turn(dx, dy) {
    this.azimuth -= dx * ORBIT_RADIANS_PER_PIXEL;
    this.elevation = Math.min(Math.max(this.elevation + dy * ORBIT_RADIANS_PER_PIXEL, -1.5), 1.5);
    this.keep();
  }

  zoom(factor) {
    this.distance = Math.min(this.distance * factor, this.limits.max_distance);
    this.keep();
  }

  keep() {  // the eye at least min_eye_z up: far enough, and high enough above the target
    const need = this.limits.min_eye_z - this.target[2], top = Math.sin(1.5);
    if (need > this.distance * top) this.distance = need / top;
    this.elevation = Math.max(this.elevation,
                              Math.asin(Math.min(Math.max(need / this.distance, -1), top)));
  }
}

// --- The page ------------------------------------------------------------------------

function query() {
  const q = new URLSearchParams(window.location.search);
  const frame = q.get("frame"), size = q.get("size"), view = q.get("view"), turn = q.get("orbit");
  const codec = q.get("codec");
  if (frame !== null && !/^\d+$/.test(frame)) fail(`frame=${frame} must be a whole number`);
  if (size !== null && !/^[1-9]\d*x[1-9]\d*$/.test(size)) fail(`size=${size} must be WxH pixels`);
  if (turn !== null && !Number.isFinite(Number(turn)))
    fail(`orbit=${turn} must be a number of degrees`);
  return {view, codec, frame: frame === null ? null : Number(frame),
          size: size === null ? null : size.split("x").map(Number),
          orbit: turn === null ? 0 : Number(turn)};
}

async function main() {
  const asked = query();
  const manifest = await load("manifest.json", "json");
  if (!manifest || manifest.kind !== KIND) fail("manifest.json is not a caustics web folder");
  if (manifest.version !== VERSION)
    fail(`manifest.json is version ${manifest.version}, and this page reads version ` +
         `${VERSION}: export the page again (caustics export web)`);
  const views = Object.keys(manifest.views);
  const viewName = asked.view === null ? views[0] : asked.view;
  if (!views.includes(viewName)) fail(`view=${asked.view} must be one of ${views.join(", ")}`);
  if (asked.frame !== null && asked.frame >= manifest.loop_frames)
    fail(`frame=${asked.frame} must be 0 to ${manifest.loop_frames - 1}`);

  const canvas = document.getElementById("pool");
  const css = asked.size || [window.innerWidth, window.innerHeight];
  const ratio = asked.size ? 1 : Math.min(window.devicePixelRatio || 1, MAX_PIXEL_RATIO);
  canvas.style.width = `${css[0]}px`;
  canvas.style.height = `${css[1]}px`;
  canvas.width = Math.round(css[0] * ratio);
  canvas.height = Math.round(css[1] * ratio);
  const gl = canvas.getContext("webgl2", {antialias: false, depth: false, alpha: false,
                                          preserveDrawingBuffer: true});
  if (!gl) fail("this browser has no WebGL 2");
  if (!gl.getExtension("EXT_color_buffer_float"))
    fail("this browser's WebGL 2 cannot draw into float targets (EXT_color_buffer_float), " +
         "which the pool's light needs: try another browser or device");
  const anisotropic = gl.getExtension("EXT_texture_filter_anisotropic");
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);   // rows of half floats are any number of bytes

  // Every file, loaded at once.
  const shaderNames = [...new Set(manifest.passes.flatMap(p => [p.vertex, p.fragment]))];
  const bufferNames = [...new Set(manifest.passes.flatMap(p => [p.draw.vertices, p.draw.indices])
                                                .filter(n => n))];
  const textureNames = Object.keys(manifest.textures);
  // A block-compressed texture: only the file of the codec this browser decodes.
  const codecs = Object.fromEntries(textureNames.filter(t => manifest.textures[t].encoding === "ktx2")
    .map(t => [t, chooseCodec(gl, t, manifest.textures[t], asked.codec)]));
  const loaded = t => {
    const spec = manifest.textures[t];
    return t in codecs ? [spec.files[spec.codecs.indexOf(codecs[t])]] : spec.files;
  };
  const [shaderTexts, buffers, textureFiles] = await Promise.all([
    Promise.all(shaderNames.map(n => load(n, "text"))),
    Promise.all(bufferNames.map(n => load(n, "arraybuffer"))),
    Promise.all(textureNames.map(t => Promise.all(
      loaded(t).map(f => load(f.file, "arraybuffer")))))]);
  const sources = Object.fromEntries(shaderNames.map((n, i) => [n, shaderTexts[i]]));
  const bufferData = Object.fromEntries(bufferNames.map((n, i) => [n, buffers[i]]));
  // Every draw within its buffers (a manifest asking for 10^9 vertices would hang the
  // browser's GPU process, not fail): indices, or whole vertices, or the 3 a fullscreen
  // triangle makes from gl_VertexID.
  for (const p of manifest.passes) {
    const d = p.draw;
    const held = d.indices ? bufferData[d.indices].byteLength / 4
      : d.vertices ? bufferData[d.vertices].byteLength / (4 * d.stride) : 3;
    if (!Number.isInteger(d.count) || d.count < 1 || d.count > held)
      fail(`pass ${p.name} draws ${d.count} vertices, but its buffers hold ${held}: ` +
           "export the page again (caustics export web)");
  }

  const textures = {};
  for (const [i, name] of textureNames.entries())
    textures[name] = await makeTexture(gl, name, manifest.textures[name], textureFiles[i],
                                       anisotropic, codecs[name]);

  const types = glslTypes(gl);
  const passes = manifest.passes.map(spec => {
    const frame = Object.keys(manifest.frames[0].uniforms[spec.name] || {});
    const pass = new Pass(gl, {...spec, frame}, sources, types);
    for (const [name, uniform] of Object.entries(spec.uniforms)) pass.set(name, uniform);
    pass.units = Object.keys(spec.samplers);
    pass.units.forEach((name, unit) => pass.set(name, {type: pass.active.get(name),
                                                       value: [unit]}));
    pass.vao = gl.createVertexArray();
    gl.bindVertexArray(pass.vao);
    const draw = spec.draw;
    if (draw.vertices) {
      gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
      gl.bufferData(gl.ARRAY_BUFFER, bufferData[draw.vertices], gl.STATIC_DRAW);
      for (const a of draw.attributes) {
        const at = gl.getAttribLocation(pass.program, a.name);
        if (at < 0) fail(`pass ${spec.name} has no attribute ${a.name}`);
        gl.enableVertexAttribArray(at);
        gl.vertexAttribPointer(at, a.components, gl.FLOAT, false, draw.stride * 4, a.offset * 4);
      }
    }
    if (draw.indices) {
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, gl.createBuffer());
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, bufferData[draw.indices], gl.STATIC_DRAW);
    }
    gl.bindVertexArray(null);
    return pass;
  });

  // The float target of the rays: supersample x the canvas a side, with depth.
  const s = manifest.supersample;
  const rays = [canvas.width * s, canvas.height * s];
  if (Math.max(...rays) > gl.getParameter(gl.MAX_RENDERBUFFER_SIZE))
    fail(`a ${rays[0]}x${rays[1]} float target is larger than this browser draws: a smaller size`);
  const colour = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D, colour);
  gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, ...rays);
  for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER])
    gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
  const depth = gl.createRenderbuffer();
  gl.bindRenderbuffer(gl.RENDERBUFFER, depth);
  gl.renderbufferStorage(gl.RENDERBUFFER, gl.DEPTH_COMPONENT24, ...rays);
  const target = gl.createFramebuffer();
  gl.bindFramebuffer(gl.FRAMEBUFFER, target);
  gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, colour, 0);
  gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, depth);
  if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE)
    fail("this browser cannot draw into an RGBA32F target with depth");
  const raysTexture = {use(unit) { gl.activeTexture(gl.TEXTURE0 + unit);
                                   gl.bindTexture(gl.TEXTURE_2D, colour); }};

  const orbit = new Orbit(manifest.views[viewName], manifest.orbit);
  orbit.azimuth += asked.orbit * Math.PI / 180;
  const state = {frame: asked.frame === null ? 0 : asked.frame,
                 playing: asked.frame === null && asked.view === null};

  function draw() {
    const camera = orbit.camera();
    const {near, far} = manifest.orbit;
    const matrix = viewProjection(camera, canvas.width / canvas.height, near, far);
    const frame = manifest.frames[state.frame];
    const quantities = {view_projection: matrix, inverse_view_projection: invert(matrix),
                        eye: camera.eye};
    for (const pass of passes) {
      const spec = pass.spec;
      const size = spec.target === "rays" ? rays : [canvas.width, canvas.height];
      gl.bindFramebuffer(gl.FRAMEBUFFER, spec.target === "rays" ? target : null);
      gl.viewport(0, 0, ...size);
      if (pass === passes[0]) {
        gl.clearColor(0, 0, 0, 0);
        gl.clearDepth(1);
        gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      }
      gl.useProgram(pass.program);
      for (const [name, quantity] of Object.entries(spec.view)) {
        if (!VIEW.includes(quantity)) fail(`pass ${spec.name}: ${quantity} is no view quantity`);
        pass.set(name, {type: pass.active.get(name),
                        value: quantity === "viewport" ? rays : quantities[quantity]});
      }
      for (const [name, uniform] of Object.entries(frame.uniforms[spec.name] || {}))
        pass.set(name, uniform);
      pass.units.forEach((name, unit) => {
        const texture = spec.samplers[name];
        (texture === RAYS ? raysTexture : textures[texture]).use(unit, state.frame);
      });
      if (spec.depth_test) gl.enable(gl.DEPTH_TEST); else gl.disable(gl.DEPTH_TEST);
      gl.bindVertexArray(pass.vao);
      if (spec.draw.indices) gl.drawElements(gl.TRIANGLES, spec.draw.count, gl.UNSIGNED_INT, 0);
      else gl.drawArrays(gl.TRIANGLES, 0, spec.draw.count);
    }
    const error = gl.getError();
    if (error !== gl.NO_ERROR) fail(`WebGL error ${error} while drawing`);
  }

  // A picture is drawn on the next animation frame only when the view changed or the
  // loop plays: an idle page draws nothing.
  let pending = false, start = 0;   // start: when frame 0 of the playing loop was shown
  const tick = now => {
    pending = false;
    if (state.playing) state.frame = loopFrame(now - start, manifest.fps, manifest.loop_frames);
    draw();
    if (state.playing) schedule();
  };
  const schedule = () => {
    if (!pending) requestAnimationFrame(tick);
    pending = true;
  };

  // Orbit and zoom: mouse drag and wheel; one finger turns, two pinch.
  const pointers = new Map();
  canvas.addEventListener("pointerdown", e => {
    canvas.setPointerCapture(e.pointerId);
    pointers.set(e.pointerId, [e.clientX, e.clientY]);
  });
  canvas.addEventListener("pointermove", e => {
    if (!pointers.has(e.pointerId)) return;
    const [x, y] = pointers.get(e.pointerId);
    if (pointers.size === 1) orbit.turn(e.clientX - x, e.clientY - y);
    if (pointers.size === 2) {
      const other = [...pointers.entries()].find(([id]) => id !== e.pointerId)[1];
      const before = Math.hypot(x - other[0], y - other[1]);
      const after = Math.hypot(e.clientX - other[0], e.clientY - other[1]);
      if (before > 0 && after > 0) orbit.zoom(before / after);
    }
    pointers.set(e.pointerId, [e.clientX, e.clientY]);
    schedule();
  });
  for (const end of ["pointerup", "pointercancel"])
    canvas.addEventListener(end, e => pointers.delete(e.pointerId));
  canvas.addEventListener("wheel", e => {
    e.preventDefault();
    orbit.zoom(Math.exp(e.deltaY * ZOOM_PER_WHEEL_PIXEL));
    schedule();
  }, {passive: false});
  const button = document.getElementById("play");
  const toggle = () => {
    state.playing = !state.playing;
    button.textContent = state.playing ? "pause" : "play";
    start = performance.now() - state.frame * 1000 / manifest.fps;
    schedule();
  };
  button.hidden = asked.frame !== null || asked.view !== null;
  button.textContent = state.playing ? "pause" : "play";
  button.addEventListener("click", toggle);
  window.addEventListener("keydown", e => { if (e.key === " ") toggle(); });

  draw();
  gl.finish();
  const readyMs = performance.now();   // since the page's navigation began
  document.title = "ready";
  console.log("caustics: ready");
  start = performance.now() - state.frame * 1000 / manifest.fps;
  if (state.playing) schedule();
  // Exposed for scripts that drive the page (scripts/page_gif.py, benchmarks/page.py):
  // orbit, frame, draw, and when the first picture was ready (ms).
  window.caustics = {orbit, state, readyMs, draw: () => { draw(); gl.finish(); }};
}

main().catch(error => {
  if (!document.title.startsWith("error")) {
    try { fail(String(error && error.message || error)); } catch (e) { /* reported */ }
  }
});
// Last: index.html checks it after the script, so a file cut short anywhere (even where
// what is left still parses) or empty ends in error:, not in "loading" for ever.
window.causticsPage = true;
