// caustics_mapping.glsl: aperiodic texture mapping at render time (GLSL 3.30 core
// and GLSL ES 3.00: include it after your #version and precision lines).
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

// BEGIN TABLES (caustics.mapping.glsl_tables(); tests/test_mapping.py checks them)
const int CAUSTICS_DOMAIN = 16777216;
const int CAUSTICS_LEVELS = 38;
const int CAUSTICS_ROOT = 2;
const uint CAUSTICS_OFFSET_MASK = 16777215u;
// children[t][i][j] at 4 t + 2 i + j (-1: none); block rows, columns of tile t
const int CAUSTICS_CHILDREN[64] = int[64](
    2, -1, -1, -1, 9, 3, 0, 12, 11, 3, 0, 14, 8, 1, 0, 13,
    11, 3, 0, 12, 8, 7, 0, 12, 9, 3, 0, 14, 9, 5, 0, 13,
    1, -1, 13, -1, 6, -1, 15, -1, 7, -1, 12, -1, 2, -1, 15, -1,
    10, 4, -1, -1, 8, 1, -1, -1, 10, 2, -1, -1, 9, 5, -1, -1);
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
// END TABLES

uint caustics_mix32(uint x) {
    x ^= x >> 16; x *= 0x7feb352du;
    x ^= x >> 15; x *= 0x846ca68bu;
    return x ^ (x >> 16);
}

int caustics_tile(ivec2 cell, uint seed) {
    // Where cell (0, 0) of this seed's tiling lies in the one quarter-plane tiling.
    int row = cell.y + CAUSTICS_DOMAIN + int(caustics_mix32(seed) & CAUSTICS_OFFSET_MASK);
    int col = cell.x + CAUSTICS_DOMAIN
            + int(caustics_mix32(seed ^ 0x9e3779b9u) & CAUSTICS_OFFSET_MASK);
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
