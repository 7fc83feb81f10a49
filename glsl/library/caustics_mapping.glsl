// caustics_mapping.glsl: aperiodic texture mapping at render time (GLSL 3.30 core
// and GLSL ES 3.00: include it after your #version and precision lines).
//
// Two functions.  caustics_tile(cell, seed) needs nothing but this file.
// caustics_irradiance(cell, frac, time) also reads an export of
// `caustics export tiles`: the atlas frames as the layers of caustics_atlas,
// caustics_scales (each slot's scale per frame) and caustics_table, an integer
// texture the host builds from tiles.json (caustics.mapping.lookup.table in
// Python; layout below).
//
// caustics_tile(cell, seed) is the Ammann tile (0..15) at a cell of the seed's
// infinite aperiodic tiling, the same tiling `caustics tiling --seed S` and
// `caustics pool --seed S` lay: cell.x is the column (east), cell.y the row
// (south; row 0 is the north edge of a pool at its origin), both within +-2^24.
// It descends the tiling's substitution hierarchy from its root, one level per
// iteration (CAUSTICS_LEVELS of them), in 32-bit integers, so it is exact at any
// cell of the domain: all blocks of a row share their height and all blocks of a
// column their width, so the child row at each level follows from the row alone
// (from the tiling's west column) and the child column from the column alone.
// A seed's tiling is a window of one quarter-plane tiling starting at
// caustics_origin(seed) (caustics.tiling.ammann.origin): to draw many cells of one
// seed, find the origin once and call caustics_tile_at(cell, origin).

// The numbers shared with caustics (caustics.core.shared) and the tiling's tables
// (caustics.tiling.ammann), generated: caustics fills these blocks when it loads or
// exports this file (caustics.gl.generated).
// BEGIN GENERATED constants
#ifndef CAUSTICS_SHARED
#define CAUSTICS_SHARED
#define CAUSTICS_WALL_NORTH 0
#define CAUSTICS_WALL_EAST 1
#define CAUSTICS_WALL_SOUTH 2
#define CAUSTICS_WALL_WEST 3
#define CAUSTICS_WALLS 4
#define CAUSTICS_SHADE_NONE 0
#define CAUSTICS_SHADE_LIT 1
#define CAUSTICS_SHADE_BLOCKED 2
#define CAUSTICS_TABLE_WIDTH 256
#define CAUSTICS_TABLE_ROWS 20
#define CAUSTICS_ROW_CODES 16
#define CAUSTICS_ROW_SLOTS 17
#define CAUSTICS_ROW_SIZES 18
#define CAUSTICS_ROW_HEADER 19
#define CAUSTICS_TRANSFER_LINEAR 0
#define CAUSTICS_TRANSFER_SQRT 1
#define CAUSTICS_MAX_REACH 2
#define CAUSTICS_STAR_BASE 8
#define CAUSTICS_VARIANT_BASE 64
#endif
// END GENERATED constants
// BEGIN GENERATED tables
const int CAUSTICS_DOMAIN = 16777216;
const int CAUSTICS_LEVELS = 38;
const int CAUSTICS_ROOT = 2;
const uint CAUSTICS_OFFSET_MASK = 16777215u;
const int CAUSTICS_ORIGIN_STEPS = 2;
// children[t][i][j] at 4 t + 2 i + j (-1: none); block rows, columns of tile t
const int CAUSTICS_CHILDREN[64] = int[64](
    2, -1, -1, -1, 9, 3, 0, 12, 11, 3, 0, 14, 8, 1, 0, 13,
    11, 3, 0, 12, 8, 7, 0, 12, 9, 3, 0, 14, 9, 5, 0, 13,
    1, -1, 13, -1, 6, -1, 15, -1, 7, -1, 12, -1, 2, -1, 15, -1,
    10, 4, -1, -1, 8, 1, -1, -1, 10, 2, -1, -1, 9, 5, -1, -1);
// edge colours [west, north, east, south] of tile t at 4 t + side
const int CAUSTICS_EDGES[64] = int[64](
    0, 1, 1, 0, 3, 2, 2, 3, 2, 4, 4, 2, 5, 3, 3, 5,
    2, 4, 2, 3, 5, 3, 2, 3, 3, 2, 4, 2, 3, 2, 3, 5,
    4, 0, 3, 1, 2, 0, 5, 1, 4, 0, 2, 0, 3, 1, 5, 1,
    1, 5, 0, 2, 1, 3, 0, 4, 1, 5, 1, 3, 0, 2, 0, 4);
const int CAUSTICS_BLOCK_ROWS[16] = int[16](
    1, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 1, 1, 1, 1);
const int CAUSTICS_BLOCK_COLS[16] = int[16](
    1, 2, 2, 2, 2, 2, 2, 2, 1, 1, 1, 1, 2, 2, 2, 2);
// a row starting with tile t spans CAUSTICS_FIB[k + CAUSTICS_BLOCK_ROWS[t] - 1] rows
// after k levels, and a column CAUSTICS_FIB[k + CAUSTICS_BLOCK_COLS[t] - 1] columns
const int CAUSTICS_FIB[40] = int[40](
    1, 1, 2, 3, 5, 8, 13, 21, 34, 55, 89, 144, 233, 377, 610, 987,
    1597, 2584, 4181, 6765, 10946, 17711, 28657, 46368, 75025, 121393, 196418, 317811, 514229, 832040, 1346269, 2178309,
    3524578, 5702887, 9227465, 14930352, 24157817, 39088169, 63245986, 102334155);
// END GENERATED tables

uint caustics_mix32(uint x) {
    x ^= x >> 16; x *= 0x7feb352du;
    x ^= x >> 15; x *= 0x846ca68bu;
    return x ^ (x >> 16);
}

// The tile of the quarter-plane tiling's west column at row ``at`` (across false), or
// of its north row at column ``at`` (across true): the row's block height or the
// column's block width is that tile's.
int caustics_line(int at, bool across) {
    int line = CAUSTICS_ROOT;
    for (int level = 0; level < CAUSTICS_LEVELS; ++level) {
        int k = CAUSTICS_LEVELS - level - 1;
        int first = CAUSTICS_CHILDREN[4 * line];
        int span = CAUSTICS_FIB[k + (across ? CAUSTICS_BLOCK_COLS[first]
                                            : CAUSTICS_BLOCK_ROWS[first]) - 1];
        bool next = (across ? CAUSTICS_BLOCK_COLS[line] : CAUSTICS_BLOCK_ROWS[line]) == 2
                 && at >= span;
        at -= next ? span : 0;
        line = next ? CAUSTICS_CHILDREN[4 * line + (across ? 1 : 2)] : first;
    }
    return line;
}

// Where cell (0, 0) of the seed's tiling lies in the quarter-plane tiling, (column,
// row): a hashed place, moved at most CAUSTICS_ORIGIN_STEPS columns east until its
// tile is square (block 1x1 or 2x2) for an even seed and oblong (2x1 or 1x2) for an
// odd one, so seeds s and s + 1 differ at cell (0, 0).  Costs up to 3 one-axis
// descents: call it once per seed, not per cell.
ivec2 caustics_origin(uint seed) {
    int row = CAUSTICS_DOMAIN + int(caustics_mix32(seed) & CAUSTICS_OFFSET_MASK);
    int col = CAUSTICS_DOMAIN + int(caustics_mix32(seed ^ 0x9e3779b9u) & CAUSTICS_OFFSET_MASK);
    bool tall = CAUSTICS_BLOCK_ROWS[caustics_line(row, false)] == 2;
    bool wide = tall == ((seed & 1u) == 0u);   // the width that gives the seed's class
    for (int step = 0; step < CAUSTICS_ORIGIN_STEPS
         && (CAUSTICS_BLOCK_COLS[caustics_line(col, true)] == 2) != wide; ++step)
        ++col;
    return ivec2(col, row);
}

// The tile at ``cell`` of the tiling whose cell (0, 0) lies at ``origin``
// (caustics_origin(seed)).
int caustics_tile_at(ivec2 cell, ivec2 origin) {
    int row = cell.y + origin.y, col = cell.x + origin.x;
    int tile = CAUSTICS_ROOT, west = CAUSTICS_ROOT, north = CAUSTICS_ROOT;
    for (int level = 0; level < CAUSTICS_LEVELS; ++level) {
        int k = CAUSTICS_LEVELS - level - 1;
        int first_row = CAUSTICS_CHILDREN[4 * west];
        int tall = CAUSTICS_FIB[k + CAUSTICS_BLOCK_ROWS[first_row] - 1];
        bool down = CAUSTICS_BLOCK_ROWS[west] == 2 && row >= tall;
        row -= down ? tall : 0;
        west = down ? CAUSTICS_CHILDREN[4 * west + 2] : first_row;
        int first_col = CAUSTICS_CHILDREN[4 * north];
        int wide = CAUSTICS_FIB[k + CAUSTICS_BLOCK_COLS[first_col] - 1];
        bool right = CAUSTICS_BLOCK_COLS[north] == 2 && col >= wide;
        col -= right ? wide : 0;
        north = right ? CAUSTICS_CHILDREN[4 * north + 1] : first_col;
        tile = CAUSTICS_CHILDREN[4 * tile + (down ? 2 : 0) + (right ? 1 : 0)];
    }
    return tile;
}

int caustics_tile(ivec2 cell, uint seed) {
    return caustics_tile_at(cell, caustics_origin(seed));
}

// --- the caustics of a floor of any size ------------------------------------------
//
// caustics_table, RGBA32I, CAUSTICS_TABLE_WIDTH texels wide:
//   rows 0-15   texel code: the corner block id of the vertex whose star (the edge
//               colours meeting there, clockwise from north) packs to code =
//               512 north + 64 east + 8 south + west; -1 where none occurs
//   row 16      texel i: (code, variant id) of the i-th variant, sorted by code =
//               tile 64^4 + nw 64^3 + ne 64^2 + se 64 + sw (its corner block ids)
//   row 17      texel v: variant v's slot in the atlas (x, y) and its map's offset
//               from its cell's north-west pixel (x, y), in pixels
//   row 18      texel v: variant v's map size (width, height) in pixels
//   row 19      texel 0: (variants, pixels per tile, reach in cells, channels)
//               texel 1: how far any map reaches beyond its cell's west, north,
//               east and south edges, in pixels (so a pixel visits only the
//               neighbours whose maps can cover it)
//               texel 2: (the atlas's transfer curve, 0, 0, 0): CAUSTICS_TRANSFER_LINEAR
//               or CAUSTICS_TRANSFER_SQRT

const int CAUSTICS_BLOCK = 2 * CAUSTICS_MAX_REACH + 3;

// The atlas's texels are decoded as value * caustics_scales(v, f), or value^2 *
// caustics_scales(v, f) where the table's transfer is CAUSTICS_TRANSFER_SQRT.  A
// compressed export (the default) uploads its KTX2 or DDS file's BC4 or EAC R11
// blocks (the square root of irradiance over the scale) with its mip levels; a
// unorm16 export uploads its 16-bit PNGs as R16 / RGB16 unsigned normalised (or, in
// WebGL 2 without EXT_texture_norm16, the samples / 65535 as R16F / RGB16F); both
// with each frame's tiles.json scales; a float export uploads its half floats with
// scales of 1.  The scale is constant over a slot, and both lookups decode texels
// before they add or filter them (caustics_trilinear), so every atlas filters and
// mipmaps in irradiance (the gutters keep slots apart).
uniform highp sampler2DArray caustics_atlas;   // layer f: frame f's atlas (tiles.json)
uniform highp sampler2D caustics_scales;       // R32F texel (v, f): frames[f].scales[v]
uniform highp isampler2D caustics_table;
uniform uint caustics_seed;                    // the tiling seed
uniform int caustics_frames;                   // the loop's frames (atlas layers)
uniform float caustics_loop_seconds;
uniform ivec4 caustics_cells;                  // lit cells: columns [x, z), rows [y, w)
uniform highp sampler2D caustics_means;        // texel (v, f): variant v's mean irradiance
                                               // over its cell in frame f (filtered lookup)

int caustics_block[CAUSTICS_BLOCK * CAUSTICS_BLOCK];  // tiles around the cell asked for

#ifdef CAUSTICS_VARIANT_CACHE
// Optional: every cell's variant precomputed once into an integer texture (texel =
// cell - caustics_variant_origin; caustics.mapping.lookup.VariantCache fills it with
// caustics_block_variant), so a pixel fetches 1 texel per neighbour instead of
// descending the hierarchy for the 49 cells around it.  Define it before the
// #include for floors drawn many times; the results are the same.
uniform highp isampler2D caustics_variant_cache;
uniform ivec2 caustics_variant_origin;
#endif

int caustics_block_tile(ivec2 local) {
    return caustics_block[(local.y + CAUSTICS_MAX_REACH + 1) * CAUSTICS_BLOCK
                          + local.x + CAUSTICS_MAX_REACH + 1];
}

// The corner block id of the vertex at the north-west corner of block cell ``local``.
int caustics_corner(ivec2 local) {
    int nw = caustics_block_tile(local + ivec2(-1, -1));
    int ne = caustics_block_tile(local + ivec2(0, -1));
    int se = caustics_block_tile(local);
    int sw = caustics_block_tile(local + ivec2(-1, 0));
    int b = CAUSTICS_STAR_BASE;  // the star's colours clockwise from north, in base b
    int code = ((CAUSTICS_EDGES[4 * nw + 2] * b + CAUSTICS_EDGES[4 * ne + 3]) * b
                + CAUSTICS_EDGES[4 * sw + 2]) * b + CAUSTICS_EDGES[4 * nw + 3];
    return texelFetch(caustics_table, ivec2(code % CAUSTICS_TABLE_WIDTH,
                                            code / CAUSTICS_TABLE_WIDTH), 0).r;
}

// The variant id of block cell ``local``: its tile and its four corners' blocks.
int caustics_block_variant(ivec2 local, int count) {
    int b = CAUSTICS_VARIANT_BASE;  // tile, nw, ne, se, sw in base b
    int code = (((caustics_block_tile(local) * b + caustics_corner(local)) * b
                 + caustics_corner(local + ivec2(1, 0))) * b
                + caustics_corner(local + ivec2(1, 1))) * b + caustics_corner(local + ivec2(0, 1));
    int lo = 0, hi = count;                    // binary search of the sorted codes
    for (int step = 0; step < 12 && hi - lo > 1; ++step) {
        int mid = (lo + hi) / 2;
        int found = texelFetch(caustics_table, ivec2(mid, CAUSTICS_ROW_CODES), 0).r;
        if (found <= code) lo = mid; else hi = mid;
    }
    return texelFetch(caustics_table, ivec2(lo, CAUSTICS_ROW_CODES), 0).g;
}

// The variant id of the cell ``offset`` from ``cell`` (caustics_fill_block(cell, ...)
// first, unless the cache is on).
int caustics_variant(ivec2 cell, ivec2 offset, int count) {
#ifdef CAUSTICS_VARIANT_CACHE
    return texelFetch(caustics_variant_cache, cell + offset - caustics_variant_origin, 0).r;
#else
    return caustics_block_variant(offset, count);
#endif
}

// The frames at ``time`` and the weight of the later one.
ivec3 caustics_frames_at(float time, out float later) {
    float phase = mod(time, caustics_loop_seconds) / caustics_loop_seconds
                * float(caustics_frames);
    int first = int(floor(phase));
    later = phase - float(first);
    first = first % caustics_frames;
    return ivec3(first, (first + 1) % caustics_frames, 0);
}

// Fill caustics_block with the tiles within reach + 1 of ``cell``.
void caustics_fill_block(ivec2 cell, int reach) {
    ivec2 origin = caustics_origin(caustics_seed);  // once, not once a cell
    for (int dy = -reach - 1; dy <= reach + 1; ++dy)
        for (int dx = -reach - 1; dx <= reach + 1; ++dx)
            caustics_block[(dy + CAUSTICS_MAX_REACH + 1) * CAUSTICS_BLOCK + dx
                           + CAUSTICS_MAX_REACH + 1] = caustics_tile_at(cell + ivec2(dx, dy),
                                                                        origin);
}

// What caustics_variant needs around ``cell``: the tiles within reach + 1, unless
// the cache gives the variants.
void caustics_begin(ivec2 cell, int reach) {
#ifndef CAUSTICS_VARIANT_CACHE
    caustics_fill_block(cell, reach);
#endif
}

// The irradiance an atlas value of 1 stands for in variant v's slot in frame f.
float caustics_scale(int v, int f) {
    return texelFetch(caustics_scales, ivec2(v, f), 0).r;
}

// A fetched or filtered atlas value as irradiance over its slot's scale.
vec3 caustics_decode(vec3 value, int transfer) {
    return transfer == CAUSTICS_TRANSFER_SQRT ? value * value : value;
}

bool caustics_lit(ivec2 from) {
    return from.x >= caustics_cells.x && from.x < caustics_cells.z
        && from.y >= caustics_cells.y && from.y < caustics_cells.w;
}

// Floor irradiance (units of the sun's perpendicular irradiance; mono in all three
// components) at ``frac`` in [0, 1)^2 of ``cell`` (x east, y south, from the cell's
// north-west corner), at ``time`` seconds of the loop: the maps of the cell and of
// its neighbours within reach added (overlap-add), frames interpolated linearly.
// Texels are fetched by integer address, so the sum is exact at any cell.
vec3 caustics_irradiance(ivec2 cell, vec2 frac, float time) {
    ivec4 head = texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0);
    int tile_px = head.y, reach = head.z;
    caustics_begin(cell, reach);
    float later;
    ivec3 frames = caustics_frames_at(time, later);
    ivec2 pixel = clamp(ivec2(floor(frac * float(tile_px))), ivec2(0), ivec2(tile_px - 1));
    // The neighbour d covers pixels [d T - west, d T + T + east) of this cell.
    ivec4 extent = texelFetch(caustics_table, ivec2(1, CAUSTICS_ROW_HEADER), 0);
    ivec2 lo = max(-((tile_px - 1 - pixel + extent.zw) / tile_px), ivec2(-reach));
    ivec2 hi = min((pixel + extent.xy) / tile_px, ivec2(reach));
    int transfer = texelFetch(caustics_table, ivec2(2, CAUSTICS_ROW_HEADER), 0).x;
    vec3 sum = vec3(0.0);
    for (int dy = lo.y; dy <= hi.y; ++dy) {
        for (int dx = lo.x; dx <= hi.x; ++dx) {
            if (!caustics_lit(cell + ivec2(dx, dy))) continue;
            int v = caustics_variant(cell, ivec2(dx, dy), head.x);
            ivec4 place = texelFetch(caustics_table, ivec2(v, CAUSTICS_ROW_SLOTS), 0);
            ivec2 size = texelFetch(caustics_table, ivec2(v, CAUSTICS_ROW_SIZES), 0).xy;
            ivec2 texel = pixel - ivec2(dx, dy) * tile_px - place.zw;
            if (any(lessThan(texel, ivec2(0))) || any(greaterThanEqual(texel, size))) continue;
            ivec2 at = place.xy + texel;
            sum += (1.0 - later) * caustics_scale(v, frames.x) * caustics_decode(
                texelFetch(caustics_atlas, ivec3(at, frames.x), 0).rgb, transfer);
            if (later > 0.0) sum += later * caustics_scale(v, frames.y) * caustics_decode(
                texelFetch(caustics_atlas, ivec3(at, frames.y), 0).rgb, transfer);
        }
    }
    return head.w == 1 ? vec3(sum.r) : sum;
}

// caustics_irradiance for a pixel that covers a patch of floor: ``dx`` and ``dy``
// are the derivatives of the floor position, in map pixels (east, south), along
// the screen's x and y (from the continuous position, so cell borders do not
// change them).  Below 4 map pixels a screen pixel (mip level 2) each
// neighbour's map is sampled trilinearly at the level those gradients give
// (caustics_trilinear: the texels decoded first, so a square-root atlas filters
// in irradiance, not in its roots, which would darken every edge): the maps are
// summed after filtering, which equals filtering the sum, and each slot's zero
// gutter (8 pixels) keeps mip levels up to 3 from mixing slots.  From 4 to 8 map
// pixels (levels 2 to 3) it blends linearly in the level into the far field,
// each cell's mean irradiance (caustics_means), which is what a footprint of
// many cells averages; from 8 on it is the far field alone.
// Needs the atlas's mip levels 0 to 3.
// Mip level ``level`` of layer ``layer`` at ``at`` (level-0 atlas pixels from its
// north-west corner), bilinear over the four nearest texels, each decoded.
vec3 caustics_bilinear(vec2 at, int level, int layer, int transfer) {
    ivec2 size = textureSize(caustics_atlas, level).xy;
    vec2 p = at / exp2(float(level)) - 0.5;
    ivec2 i = ivec2(floor(p));
    vec2 w = p - vec2(i);
    ivec2 lo = clamp(i, ivec2(0), size - 1), hi = clamp(i + 1, ivec2(0), size - 1);
    vec3 a = caustics_decode(texelFetch(caustics_atlas, ivec3(lo.x, lo.y, layer), level).rgb,
                             transfer);
    vec3 b = caustics_decode(texelFetch(caustics_atlas, ivec3(hi.x, lo.y, layer), level).rgb,
                             transfer);
    vec3 c = caustics_decode(texelFetch(caustics_atlas, ivec3(lo.x, hi.y, layer), level).rgb,
                             transfer);
    vec3 d = caustics_decode(texelFetch(caustics_atlas, ivec3(hi.x, hi.y, layer), level).rgb,
                             transfer);
    return mix(mix(a, b, w.x), mix(c, d, w.x), w.y);
}

// Trilinear filtering at mip level ``lod`` (clamped to levels 0 to 3; a NaN, from the
// derivatives of a pixel whose neighbours see no floor, is level 0), in irradiance.
// Each fetch names its level as a constant: Mesa's llvmpipe fetched some pixels of
// a 2x2 quad at a neighbour's level when the level varied across it (isolated
// speckles, 47 dB between an R16 and a float32 atlas of the same maps).
vec3 caustics_trilinear(vec2 at, float lod, int layer, int transfer) {
    float level = lod > 0.0 ? min(lod, 3.0) : 0.0;   // comparisons with NaN are false
    vec3 sum = vec3(0.0);
    for (int k = 0; k <= 3; ++k) {
        float w = 1.0 - abs(level - float(k));
        if (w > 0.0) sum += w * caustics_bilinear(at, k, layer, transfer);
    }
    return sum;
}

vec3 caustics_irradiance_filtered(ivec2 cell, vec2 frac, float time, vec2 dx, vec2 dy) {
    ivec4 head = texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0);
    int tile_px = head.y, reach = head.z;
    caustics_begin(cell, reach);
    float later;
    ivec3 frames = caustics_frames_at(time, later);
    float lod = log2(max(max(length(dx), length(dy)), 1e-6));
    float far = lod > 2.0 ? min(lod - 2.0, 1.0) : 0.0;   // NaN: the maps, not the far field
    vec3 sum = vec3(0.0);
    if (far > 0.0 && caustics_lit(cell)) {
        int v = caustics_variant(cell, ivec2(0), head.x);
        sum += far * ((1.0 - later) * texelFetch(caustics_means, ivec2(v, frames.x), 0).rgb
                      + later * texelFetch(caustics_means, ivec2(v, frames.y), 0).rgb);
    }
    if (far < 1.0) {
        int transfer = texelFetch(caustics_table, ivec2(2, CAUSTICS_ROW_HEADER), 0).x;
        vec2 at_px = frac * float(tile_px);
        for (int oy = -reach; oy <= reach; ++oy) {
            for (int ox = -reach; ox <= reach; ++ox) {
                if (!caustics_lit(cell + ivec2(ox, oy))) continue;
                int v = caustics_variant(cell, ivec2(ox, oy), head.x);
                ivec4 place = texelFetch(caustics_table, ivec2(v, CAUSTICS_ROW_SLOTS), 0);
                vec2 size = vec2(texelFetch(caustics_table, ivec2(v, CAUSTICS_ROW_SIZES), 0).xy);
                vec2 texel = at_px - vec2(ivec2(ox, oy) * tile_px + place.zw);
                if (any(lessThan(texel, vec2(-1.0))) || any(greaterThan(texel, size + 1.0)))
                    continue;
                vec2 at = vec2(place.xy) + texel;
                sum += (1.0 - far) * (
                    (1.0 - later) * caustics_scale(v, frames.x)
                    * caustics_trilinear(at, lod, frames.x, transfer)
                    + later * caustics_scale(v, frames.y)
                    * caustics_trilinear(at, lod, frames.y, transfer));
            }
        }
    }
    return head.w == 1 ? vec3(sum.r) : sum;
}
