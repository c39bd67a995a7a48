// Uniform-grid neighbour search shared by both backends: the cell and column of a position, its
// sort key, the iteration over the 3x3x3 neighbourhood as 9 contiguous rows of the sorted arrays,
// and the order in which every neighbour sum runs (kSumLanes partial sums, by row: below).
// The particles of column k (the sort key) are [start(k), start(k + 1)) of the sorted arrays; those
// of cell (cx, cy, cz) are the run of its kSubCells columns. Where the starts are kept (a dense
// array over the box, or compacted tiles through a hash table): CellStarts, below.
#pragma once

#include <cstdint>

#include "params.hpp"

namespace sphcore {

// A column's sort key (below): 64-bit, so that any box the grid allows has its keys.
using GridKey = std::uint64_t;

// --- Where the column starts are kept ---
// Keys are cut into tiles of kTileColumns consecutive keys (kTileCells cells of a row; a tile may
// run on into the next row, which changes nothing below). A row's neighbour range spans at most 3
// cells, fewer than a tile, so it touches at most two tiles, adjacent ones.
// Dense: start[k] for every key k of the box, and start[columns] = n.
// Tiled: the tiles that hold particles, numbered in key order by their slot s, each with its
// kTileColumns starts at start[s kTileColumns + c] (c the key's place in the tile), and after the
// last slot m one more, start[m kTileColumns] = n. The invariant that makes a row one range again:
// no particle lies between two occupied tiles of consecutive slots, so start[(s + 1) kTileColumns]
// (the next slot's first start) is also where tile s ends, and any unoccupied tile contributes an
// empty range at the start of the next occupied one. A hash table (open addressing, linear
// probing, at most half full) maps a tile to its slot. The table's layout may depend on the order
// of insertion (the GPU's), the slot it finds for a tile never does: results are those of the
// dense layout to the bit.
constexpr int kTileCellBits = 4;
constexpr int kTileCells = 1 << kTileCellBits;
constexpr int kTileColumnBits = kTileCellBits + kSubCellBits;
constexpr GridKey kTileColumns = GridKey(1) << kTileColumnBits;
static_assert(kTileCells >= 3, "a neighbour row (3 cells) must touch at most two tiles");
constexpr GridKey kNoTile = ~GridKey(0);  // an empty table entry (no key's tile: keys < 2^62)
constexpr unsigned kNoSlot = ~0u;

// A table entry: a tile and its slot (16 bytes: one load a probe).
struct alignas(16) TileEntry {
    GridKey tile;
    GridKey slot;
};

// Fibonacci hashing (Knuth, TAOCP vol. 3, 6.4): the product's high word, masked to the table.
SPH_HD inline unsigned tile_hash(GridKey tile, unsigned mask) {
    return unsigned((tile * 0x9E3779B97F4A7C15ull) >> 32) & mask;
}

struct CellStarts {
    const unsigned* start = nullptr;
    const TileEntry* tiles = nullptr;  // null: the dense layout
    unsigned tile_mask = 0;            // the table's entries - 1 (a power of two less one)
};

// Read-only loads: through the read-only data cache on the GPU (the starts and the table do not
// change during a pair kernel).
SPH_HD inline unsigned load_start(const unsigned* a, std::size_t i) {
#if defined(__CUDA_ARCH__)
    return __ldg(a + i);
#else
    return a[i];
#endif
}
SPH_HD inline TileEntry load_entry(const TileEntry* t, unsigned i) {
#if defined(__CUDA_ARCH__)
    const ulonglong2 e = __ldg(reinterpret_cast<const ulonglong2*>(t + i));
    return TileEntry{e.x, e.y};
#else
    return t[i];
#endif
}

// The slot of `tile`, or kNoSlot if it holds no particle.
SPH_HD inline unsigned find_tile(const CellStarts& g, GridKey tile) {
    for (unsigned i = tile_hash(tile, g.tile_mask);; i = (i + 1) & g.tile_mask) {
        const TileEntry e = load_entry(g.tiles, i);
        if (e.tile == tile) return unsigned(e.slot);
        if (e.tile == kNoTile) return kNoSlot;
    }
}

// The particles of columns [first, last) (first < last, at most kTileColumns apart): [begin, end).
SPH_HD inline void column_range(const CellStarts& g, GridKey first, GridKey last, unsigned& begin, unsigned& end) {
    if (!g.tiles) {
        begin = load_start(g.start, std::size_t(first));
        end = load_start(g.start, std::size_t(last));
        return;
    }
    const GridKey t0 = first >> kTileColumnBits, t1 = (last - 1) >> kTileColumnBits;
    const unsigned s0 = find_tile(g, t0), s1 = t1 == t0 ? s0 : find_tile(g, t1);
    if (s0 == kNoSlot && s1 == kNoSlot) {
        begin = end = 0;
        return;
    }
    // first's start in its tile, else (t0 empty) where t1 starts; last's, at its place in t1 (up to
    // the tile's end: the next slot's first start), else (t1 empty) where t0 ends
    begin = load_start(g.start, s0 != kNoSlot ? std::size_t(s0) * kTileColumns + std::size_t(first & (kTileColumns - 1))
                                              : std::size_t(s1) * kTileColumns);
    end = load_start(g.start, s1 != kNoSlot ? std::size_t(s1) * kTileColumns + std::size_t(last - (t1 << kTileColumnBits))
                                            : (std::size_t(s0) + 1) * kTileColumns);
}

SPH_HD inline int clamp_int(int v, int lo, int hi) { return v < lo ? lo : (v > hi ? hi : v); }

// Cell coordinate along one axis. Positions outside the box (walls off) clamp to the border
// cells; clamping is monotone and never widens a gap, so pairs closer than h stay in adjacent
// cells and the search stays exact.
template <class Real>
SPH_HD inline int cell_coord(Real x, Real origin, Real inv_cell, int n) {
    const Real c = (x - origin) * inv_cell;
    // compare before converting: a huge or non-finite c must not overflow the int conversion
    if (!(c >= Real(0))) return 0;
    if (c >= Real(n)) return n - 1;
    return clamp_int(int(c), 0, n - 1);
}

template <class Real>
SPH_HD inline void cell_of(Real x, Real y, Real z, const SimParams<Real>& p, int& cx, int& cy, int& cz) {
    cx = cell_coord(x, p.grid_origin.x, p.inv_cell, p.nx);
    cy = cell_coord(y, p.grid_origin.y, p.inv_cell, p.ny);
    cz = cell_coord(z, p.grid_origin.z, p.inv_cell, p.nz);
}

// Sort key of a particle: its column (params.hpp), numbered x fastest, so that a row of cells is
// one contiguous run of keys. Its cell is (column / kSubCells, y, z): both come from the same
// scaled coordinate, so they agree exactly.
template <class Real>
SPH_HD inline GridKey sort_key(Real x, Real y, Real z, const SimParams<Real>& p) {
    const int column = cell_coord(x, p.grid_origin.x, p.inv_column, p.columns);
    const int cy = cell_coord(y, p.grid_origin.y, p.inv_cell, p.ny);
    const int cz = cell_coord(z, p.grid_origin.z, p.inv_cell, p.nz);
    return (GridKey(cz) * GridKey(p.ny) + GridKey(cy)) * GridKey(p.columns) + GridKey(column);
}

// The first column of row (y, z) of the grid: the row's cells' columns follow it in x order.
template <class Real>
SPH_HD inline GridKey row_base(int y, int z, const SimParams<Real>& p) {
    return (GridKey(z) * GridKey(p.ny) + GridKey(y)) * GridKey(p.columns);
}

// The cell of key k's column (the inverse of sort_key on cells).
template <class Real>
SPH_HD inline void cell_of_key(GridKey k, const SimParams<Real>& p, int& cx, int& cy, int& cz) {
    const GridKey row = k / GridKey(p.columns);
    cx = int(k % GridKey(p.columns)) >> kSubCellBits;
    cy = int(row % GridKey(p.ny));
    cz = int(row / GridKey(p.ny));
}

// The 9 rows around a cell are numbered by their place: position (dz + 1) * 3 + (dy + 1) for the row
// of cells at (cy + dy, cz + dz). Positions ascend as the rows' sorted indices do.
constexpr int kRowPositions = 9;
SPH_HD constexpr int row_position(int dy, int dz) { return (dz + 1) * 3 + (dy + 1); }
// Its inverse: the row at `position` is that of cells (cy + row_dy(position), cz + row_dz(position)).
SPH_HD constexpr int row_dy(int position) { return position % 3 - 1; }
SPH_HD constexpr int row_dz(int position) { return position / 3 - 1; }
static_assert(row_dy(row_position(1, -1)) == 1 && row_dz(row_position(1, -1)) == -1 &&
                  row_dy(row_position(-1, 1)) == -1 && row_dz(row_position(-1, 1)) == 1,
              "row_dy and row_dz invert row_position");

// Calls row(begin, end, position) for each of the (up to) 9 rows of cells around (cx, cy, cz).
// (Under nvcc the row functor is a device lambda; the host instantiation is never emitted.)
#if defined(__CUDACC__)
#pragma nv_exec_check_disable
#endif
template <class Real, class RowFn>
SPH_HD inline void for_each_neighbour_row(int cx, int cy, int cz, const SimParams<Real>& p,
                                          const CellStarts& cells, RowFn&& row) {
    const int x0 = cx > 0 ? cx - 1 : 0;
    const int x1 = cx < p.nx - 1 ? cx + 1 : p.nx - 1;
    const int z0 = cz > 0 ? cz - 1 : 0, z1 = cz < p.nz - 1 ? cz + 1 : p.nz - 1;
    const int y0 = cy > 0 ? cy - 1 : 0, y1 = cy < p.ny - 1 ? cy + 1 : p.ny - 1;
    for (int z = z0; z <= z1; ++z)
        for (int y = y0; y <= y1; ++y) {
            const GridKey base = row_base(y, z, p);
            unsigned begin, end;
            column_range(cells, base + GridKey(x0 * kSubCells), base + GridKey((x1 + 1) * kSubCells), begin, end);
            row(begin, end, row_position(y - cy, z - cz));
        }
}

// A particle's place in the grid, for its pruned rows: its cell, its x in cell units and its y and
// z past the cell's lower faces. Along y and z unclamped: for a particle beyond a border face the
// gaps below only shrink (more is kept). Along x clamped to the grid, as the columns are: a
// particle beyond an x face then searches from that face, where its neighbours' columns sit.
template <class Real>
struct RowFrame {
    int cx, cy, cz;
    Real ux, fy, fz;
};
template <class Real>
SPH_HD inline RowFrame<Real> row_frame(Real x, Real y, Real z, const SimParams<Real>& p) {
    RowFrame<Real> f;
    cell_of(x, y, z, p, f.cx, f.cy, f.cz);
    const Real ux_raw = (x - p.grid_origin.x) * p.inv_cell;
    f.ux = !(ux_raw >= Real(0)) ? Real(0) : (ux_raw > Real(p.nx) ? Real(p.nx) : ux_raw);
    f.fy = (y - p.grid_origin.y) * p.inv_cell - Real(f.cy);
    f.fz = (z - p.grid_origin.z) * p.inv_cell - Real(f.cz);
    return f;
}

// The neighbour row at `position` of the particle at frame f, cut to the particles that can lie
// within h of it: false if the row is off the grid or its cells are h or more away across y and
// z, else true with [begin, end) the row cut to the columns that overlap the x window
// |x_j - x| < sqrt(h^2 - d_yz^2).
// A margin of kPruneMargin cells keeps every cut conservative under rounding: a pair it drops is
// at least (1 + margin) h apart, so W, grad W and lap W of it are exactly 0 and dropping it
// changes no sum by a single bit. (The CPU backend visits the full rows: same results.)
constexpr double kPruneMargin = 1e-3;

// pruned_row's cut as columns: the row's particles are those of columns [first, last) (column_range).
// (Apart, so that a GPU kernel can find them before the sort's grid is there.)
template <class Real>
SPH_HD inline bool pruned_row_columns(const RowFrame<Real>& f, int position, const SimParams<Real>& p,
                                      GridKey& first, GridKey& last) {
    const int zz = f.cz + row_dz(position), yy = f.cy + row_dy(position);
    if (zz < 0 || zz >= p.nz || yy < 0 || yy >= p.ny) return false;
    const Real gz = zz < f.cz ? f.fz : (zz > f.cz ? Real(1) - f.fz : Real(0));
    const Real gy = yy < f.cy ? f.fy : (yy > f.cy ? Real(1) - f.fy : Real(0));
    const Real d2 = (gz > Real(0) ? gz * gz : Real(0)) + (gy > Real(0) ? gy * gy : Real(0));
    const Real reach = Real(1 + kPruneMargin), reach2 = reach * reach;
    if (d2 >= reach2) return false;
    const int x0 = f.cx > 0 ? f.cx - 1 : 0;
    const int x1 = f.cx < p.nx - 1 ? f.cx + 1 : p.nx - 1;
    // the row's first and last column, as reals: the window is clipped to them before the
    // (flooring) conversion; a window starting at lo_col reaches into column floor(lo_col)
    const Real row_lo = Real(x0 * kSubCells), row_hi = Real((x1 + 1) * kSubCells - 1);
    const Real w = sph_sqrt(reach2 - d2) + Real(kPruneMargin);
    const Real lo_col = (f.ux - w) * Real(kSubCells), hi_col = (f.ux + w) * Real(kSubCells);
    if (lo_col >= row_hi + Real(1) || hi_col < row_lo) return false;
    const unsigned lo = unsigned(lo_col > row_lo ? lo_col : row_lo);  // floor: both >= 0
    const unsigned hi = unsigned(hi_col < row_hi ? hi_col : row_hi);
    const GridKey base = row_base(yy, zz, p);
    first = base + lo;
    last = base + hi + 1;
    return true;
}

template <class Real>
SPH_HD inline bool pruned_row(const RowFrame<Real>& f, int position, const SimParams<Real>& p,
                              const CellStarts& cells, unsigned& begin, unsigned& end) {
    GridKey first, last;
    if (!pruned_row_columns(f, position, p, first, last)) return false;
    column_range(cells, first, last, begin, end);
    return true;
}

// Like for_each_neighbour_row, but each row pruned to the particles that can lie within h of
// (x, y, z) (pruned_row): row(begin, end, position) for each row kept.
#if defined(__CUDACC__)
#pragma nv_exec_check_disable
#endif
template <class Real, class RowFn>
SPH_HD inline void for_each_pruned_row(Real x, Real y, Real z, const SimParams<Real>& p, const CellStarts& cells,
                                       RowFn&& row) {
    const RowFrame<Real> f = row_frame(x, y, z, p);
    for (int position = 0; position < kRowPositions; ++position) {
        unsigned begin, end;
        if (pruned_row(f, position, p, cells, begin, end)) row(begin, end, position);
    }
}

// Every neighbour sum (density, force) is split into kSumLanes partial sums by row: the neighbours
// in the row at position r go to partial r % kSumLanes (row_partial), each partial adds its rows in
// increasing position and each row's neighbours in increasing sorted index j, and the partials are
// then combined by halving (for_each_fold). The GPU runs each partial in its own thread, or all of
// them in one, and the CPU in its own registers, and both round identically. (Pruned-away
// neighbours add exactly zero, so they do not disturb this order either.) By row, not by j: a
// thread then walks whole rows, so a warp's lanes run a row's candidates back to back, unaligned,
// and a thread of four walks only its own rows (bench/NOTES.md, "Partials by row"). A build setting
// (CMake SPHCORE_SUM_LANES).
#ifndef SPHCORE_SUM_LANES
#define SPHCORE_SUM_LANES 4
#endif
constexpr unsigned kSumLanes = SPHCORE_SUM_LANES;
static_assert(kSumLanes >= 1 && kSumLanes <= 32 && (kSumLanes & (kSumLanes - 1)) == 0,
              "SPHCORE_SUM_LANES must be a power of two from 1 to 32");

// The partial that sums the row at `position`.
SPH_HD constexpr unsigned row_partial(int position) { return unsigned(position) & (kSumLanes - 1); }

// The position of partial q's s-th row (its rows in increasing position), or -1 if it has fewer.
SPH_HD constexpr int partial_row(unsigned q, int s) {
    for (int position = 0; position < kRowPositions; ++position)
        if (row_partial(position) == q && s-- == 0) return position;
    return -1;
}

// The most rows one partial sums.
SPH_HD constexpr int rows_per_partial() {
    int most = 0;
    for (unsigned q = 0; q < kSumLanes; ++q) {
        int rows = 0;
        while (partial_row(q, rows) >= 0) ++rows;
        most = rows > most ? rows : most;
    }
    return most;
}
constexpr int kRowsPerPartial = rows_per_partial();

// The combination, partial sums s[0..kSumLanes): for o = kSumLanes/2, ..., 2, 1 in turn, s[q] += s[q + o]
// for every q < o; the sum is then s[0]. fold(o) does one round.
template <class FoldFn>
SPH_HD inline void for_each_fold(FoldFn&& fold) {
    for (unsigned o = kSumLanes / 2; o > 0; o /= 2) fold(o);
}

// The row ranges of for_each_neighbour_row, collected (for loops that must not nest a functor),
// in increasing position.
struct NeighbourRows {
    unsigned begin[kRowPositions], end[kRowPositions];
    unsigned partial[kRowPositions];  // row_partial of each row's position
    int count = 0;
    // Row r's end if partial q sums it, else its begin: [begin[r], partial_end(r, q)) are the
    // candidates of row r that partial q adds.
    SPH_HD unsigned partial_end(int r, unsigned q) const { return partial[r] == q ? end[r] : begin[r]; }
};

template <class Real>
SPH_HD inline NeighbourRows neighbour_rows(int cx, int cy, int cz, const SimParams<Real>& p, const CellStarts& cells) {
    NeighbourRows rows;
    for_each_neighbour_row(cx, cy, cz, p, cells, [&](unsigned b, unsigned e, int position) {
        rows.begin[rows.count] = b;
        rows.end[rows.count] = e;
        rows.partial[rows.count] = row_partial(position);
        ++rows.count;
    });
    return rows;
}

}  // namespace sphcore
