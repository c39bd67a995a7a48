// Uniform-grid neighbour search shared by both backends: the cell and column of a position, its
// sort key, the iteration over the 3x3x3 neighbourhood as 9 contiguous rows of the sorted arrays,
// and the order in which every neighbour sum runs (kSumLanes partial sums).
// cell_start has columns()+1 entries: the particles of column k (the sort key) are
// [cell_start[k], cell_start[k+1]); those of cell (cx, cy, cz) are the run of its kSubCells columns.
#pragma once

#include "params.hpp"

namespace sphcore {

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
SPH_HD inline unsigned sort_key(Real x, Real y, Real z, const SimParams<Real>& p) {
    const int column = cell_coord(x, p.grid_origin.x, p.inv_column, p.columns);
    const int cy = cell_coord(y, p.grid_origin.y, p.inv_cell, p.ny);
    const int cz = cell_coord(z, p.grid_origin.z, p.inv_cell, p.nz);
    return unsigned((cz * p.ny + cy) * p.columns + column);
}

// The first column of row (y, z) of the grid: the row's cells' columns follow it in x order.
template <class Real>
SPH_HD inline unsigned row_base(int y, int z, const SimParams<Real>& p) { return unsigned((z * p.ny + y) * p.columns); }

// Calls row(begin, end) for each of the (up to) 9 rows of cells around (cx, cy, cz).
// (Under nvcc the row functor is a device lambda; the host instantiation is never emitted.)
#if defined(__CUDACC__)
#pragma nv_exec_check_disable
#endif
template <class Real, class RowFn>
SPH_HD inline void for_each_neighbour_row(int cx, int cy, int cz, const SimParams<Real>& p,
                                          const unsigned* cell_start, RowFn&& row) {
    const int x0 = cx > 0 ? cx - 1 : 0;
    const int x1 = cx < p.nx - 1 ? cx + 1 : p.nx - 1;
    const int z0 = cz > 0 ? cz - 1 : 0, z1 = cz < p.nz - 1 ? cz + 1 : p.nz - 1;
    const int y0 = cy > 0 ? cy - 1 : 0, y1 = cy < p.ny - 1 ? cy + 1 : p.ny - 1;
    for (int z = z0; z <= z1; ++z)
        for (int y = y0; y <= y1; ++y) {
            const unsigned base = row_base(y, z, p);
            row(cell_start[base + x0 * kSubCells], cell_start[base + (x1 + 1) * kSubCells]);
        }
}

// Like for_each_neighbour_row, but each row cut to the particles that can lie within h of
// (x, y, z): rows whose cells are h or more away across y and z are skipped, and the rest are
// cut to the columns that overlap the x window |x_j - x| < sqrt(h^2 - d_yz^2).
// A margin of kPruneMargin cells keeps every cut conservative under rounding: a pair it drops is
// at least (1 + margin) h apart, so W, grad W and lap W of it are exactly 0 and dropping it
// changes no sum by a single bit. (The CPU backend visits the full rows: same results.)
constexpr double kPruneMargin = 1e-3;

#if defined(__CUDACC__)
#pragma nv_exec_check_disable
#endif
template <class Real, class RowFn>
SPH_HD inline void for_each_pruned_row(Real x, Real y, Real z, const SimParams<Real>& p, const unsigned* cell_start,
                                       RowFn&& row) {
    int cx, cy, cz;
    cell_of(x, y, z, p, cx, cy, cz);
    // Position in cell units. Along y and z unclamped: for a particle beyond a border face the
    // gaps below only shrink (more is kept). Along x clamped to the grid, as the columns are: a
    // particle beyond an x face then searches from that face, where its neighbours' columns sit.
    const Real ux_raw = (x - p.grid_origin.x) * p.inv_cell;
    const Real ux = !(ux_raw >= Real(0)) ? Real(0) : (ux_raw > Real(p.nx) ? Real(p.nx) : ux_raw);
    const Real uy = (y - p.grid_origin.y) * p.inv_cell, uz = (z - p.grid_origin.z) * p.inv_cell;
    const Real fy = uy - Real(cy), fz = uz - Real(cz);
    const Real reach = Real(1 + kPruneMargin), reach2 = reach * reach;
    const int x0 = cx > 0 ? cx - 1 : 0;
    const int x1 = cx < p.nx - 1 ? cx + 1 : p.nx - 1;
    const int z0 = cz > 0 ? cz - 1 : 0, z1 = cz < p.nz - 1 ? cz + 1 : p.nz - 1;
    const int y0 = cy > 0 ? cy - 1 : 0, y1 = cy < p.ny - 1 ? cy + 1 : p.ny - 1;
    // the row's first and last column, as reals: the window is clipped to them before the
    // (flooring) conversion; a window starting at lo_col reaches into column floor(lo_col)
    const Real row_lo = Real(x0 * kSubCells), row_hi = Real((x1 + 1) * kSubCells - 1);
    for (int zz = z0; zz <= z1; ++zz) {
        const Real gz = zz < cz ? fz : (zz > cz ? Real(1) - fz : Real(0));
        const Real gz2 = gz > Real(0) ? gz * gz : Real(0);
        for (int yy = y0; yy <= y1; ++yy) {
            const Real gy = yy < cy ? fy : (yy > cy ? Real(1) - fy : Real(0));
            const Real d2 = gz2 + (gy > Real(0) ? gy * gy : Real(0));
            if (d2 >= reach2) continue;
            const Real w = sph_sqrt(reach2 - d2) + Real(kPruneMargin);
            const Real lo_col = (ux - w) * Real(kSubCells), hi_col = (ux + w) * Real(kSubCells);
            if (lo_col >= row_hi + Real(1) || hi_col < row_lo) continue;
            const unsigned lo = unsigned(lo_col > row_lo ? lo_col : row_lo);  // floor: both >= 0
            const unsigned hi = unsigned(hi_col < row_hi ? hi_col : row_hi);
            const unsigned base = row_base(yy, zz, p);
            row(cell_start[base + lo], cell_start[base + hi + 1]);
        }
    }
}

// Every neighbour sum (density, force) is split into kSumLanes partial sums: the neighbour at
// sorted index j goes to partial j % kSumLanes, each partial adds its neighbours in increasing j,
// and the partials are then combined by halving (for_each_fold). The GPU runs each partial in its
// own thread and the CPU in its own register, and both round identically. (Pruned-away neighbours
// add exactly zero, so they do not disturb this order either.) A build setting (CMake
// SPHCORE_SUM_LANES): more lanes shorten each GPU thread's serial chain, fewer waste fewer
// threads at the ends of short rows (bench/NOTES.md).
#ifndef SPHCORE_SUM_LANES
#define SPHCORE_SUM_LANES 4
#endif
constexpr unsigned kSumLanes = SPHCORE_SUM_LANES;
static_assert(kSumLanes >= 1 && kSumLanes <= 32 && (kSumLanes & (kSumLanes - 1)) == 0,
              "SPHCORE_SUM_LANES must be a power of two from 1 to 32");

// The first index >= begin that belongs to partial `lane`.
SPH_HD inline unsigned first_in_lane(unsigned begin, unsigned lane) { return begin + ((lane - begin) & (kSumLanes - 1)); }

// The combination, partial sums s[0..kSumLanes): for o = kSumLanes/2, ..., 2, 1 in turn, s[q] += s[q + o]
// for every q < o; the sum is then s[0]. fold(o) does one round.
template <class FoldFn>
SPH_HD inline void for_each_fold(FoldFn&& fold) {
    for (unsigned o = kSumLanes / 2; o > 0; o /= 2) fold(o);
}

// The row ranges of for_each_neighbour_row, collected (for loops that must not nest a functor).
struct NeighbourRows {
    unsigned begin[9], end[9];
    int count = 0;
};

template <class Real>
SPH_HD inline NeighbourRows neighbour_rows(int cx, int cy, int cz, const SimParams<Real>& p, const unsigned* cell_start) {
    NeighbourRows rows;
    for_each_neighbour_row(cx, cy, cz, p, cell_start, [&](unsigned b, unsigned e) {
        rows.begin[rows.count] = b;
        rows.end[rows.count] = e;
        ++rows.count;
    });
    return rows;
}

}  // namespace sphcore
