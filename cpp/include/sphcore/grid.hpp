// Uniform-grid neighbour search shared by both backends: the cell of a position, its key, and
// the iteration over the 3x3x3 neighbourhood as 9 contiguous rows of the cell-sorted arrays.
// cell_start has cells()+1 entries: particles of cell c are [cell_start[c], cell_start[c+1]).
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

template <class Real>
SPH_HD inline unsigned cell_key(int cx, int cy, int cz, const SimParams<Real>& p) {
    return unsigned((cz * p.ny + cy) * p.nx + cx);
}

// Sort key of a particle: its cell, then its x sub-bin within the cell (clamped, so particles
// beyond a border face sort at that face's end). Sorting by it (stably, from id order) puts every
// row of cells in x order, up to a sub-bin.
template <class Real>
SPH_HD inline unsigned sort_key(Real x, Real y, Real z, const SimParams<Real>& p) {
    int cx, cy, cz;
    cell_of(x, y, z, p, cx, cy, cz);
    const Real f = ((x - p.grid_origin.x) * p.inv_cell - Real(cx)) * Real(kSubBins);
    const int q = !(f >= Real(0)) ? 0 : (f >= Real(kSubBins) ? kSubBins - 1 : int(f));
    return (cell_key(cx, cy, cz, p) << kSubBinBits) | unsigned(q);
}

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
            const unsigned base = unsigned((z * p.ny + y) * p.nx);
            row(cell_start[base + x0], cell_start[base + x1 + 1]);
        }
}

// Like for_each_neighbour_row, but each row cut to the particles that can lie within h of
// (x, y, z): rows whose cells are h or more away across y and z are skipped, and the rest are
// cut by binary search on the sorted keys to the x window |x_j - x| < sqrt(h^2 - d_yz^2).
// A margin of kPruneMargin cells keeps every cut conservative under rounding: a pair it drops is
// at least (1 + margin) h apart, so W, grad W and lap W of it are exactly 0 and dropping it
// changes no sum by a single bit. (The CPU backend visits the full rows: same results.)
constexpr double kPruneMargin = 1e-3;

#if defined(__CUDACC__)
#pragma nv_exec_check_disable
#endif
template <class Real, class RowFn>
SPH_HD inline void for_each_pruned_row(Real x, Real y, Real z, const SimParams<Real>& p, const unsigned* cell_start,
                                       const unsigned* sorted_keys, RowFn&& row) {
    int cx, cy, cz;
    cell_of(x, y, z, p, cx, cy, cz);
    // Position in cell units. Along y and z unclamped: for a particle beyond a border face the
    // gaps below only shrink (more is kept). Along x clamped to the grid, as the sub-bins are: a
    // particle beyond an x face then searches from that face, where its neighbours' bins sit.
    const Real ux_raw = (x - p.grid_origin.x) * p.inv_cell;
    const Real ux = !(ux_raw >= Real(0)) ? Real(0) : (ux_raw > Real(p.nx) ? Real(p.nx) : ux_raw);
    const Real uy = (y - p.grid_origin.y) * p.inv_cell, uz = (z - p.grid_origin.z) * p.inv_cell;
    const Real fy = uy - Real(cy), fz = uz - Real(cz);
    const Real reach = Real(1 + kPruneMargin), reach2 = reach * reach;
    const int x0 = cx > 0 ? cx - 1 : 0;
    const int x1 = cx < p.nx - 1 ? cx + 1 : p.nx - 1;
    const int z0 = cz > 0 ? cz - 1 : 0, z1 = cz < p.nz - 1 ? cz + 1 : p.nz - 1;
    const int y0 = cy > 0 ? cy - 1 : 0, y1 = cy < p.ny - 1 ? cy + 1 : p.ny - 1;
    for (int zz = z0; zz <= z1; ++zz) {
        const Real gz = zz < cz ? fz : (zz > cz ? Real(1) - fz : Real(0));
        const Real gz2 = gz > Real(0) ? gz * gz : Real(0);
        for (int yy = y0; yy <= y1; ++yy) {
            const Real gy = yy < cy ? fy : (yy > cy ? Real(1) - fy : Real(0));
            const Real d2 = gz2 + (gy > Real(0) ? gy * gy : Real(0));
            if (d2 >= reach2) continue;
            const Real w = sph_sqrt(reach2 - d2) + Real(kPruneMargin);
            const unsigned base = unsigned((zz * p.ny + yy) * p.nx);
            // x window in global sub-bins, clipped to the row's cells
            const Real lo_bin = (ux - w) * Real(kSubBins), hi_bin = (ux + w) * Real(kSubBins);
            const Real row_lo = Real(x0 * kSubBins), row_hi = Real((x1 + 1) * kSubBins - 1);
            if (lo_bin > row_hi || hi_bin < row_lo) continue;
            const unsigned lo = unsigned(lo_bin > row_lo ? lo_bin : row_lo);  // floor: both >= 0
            const unsigned hi = unsigned(hi_bin < row_hi ? hi_bin : row_hi);
            const unsigned key_lo = (base << kSubBinBits) + lo, key_hi = (base << kSubBinBits) + hi;
            unsigned b = cell_start[base + x0], e = cell_start[base + x1 + 1];
            for (unsigned n = e - b; n > 0;) {  // first key >= key_lo
                const unsigned half = n / 2;
                if (sorted_keys[b + half] < key_lo) { b += half + 1; n -= half + 1; } else n = half;
            }
            unsigned last = b;
            for (unsigned n = e - b; n > 0;) {  // first key > key_hi
                const unsigned half = n / 2;
                if (sorted_keys[last + half] <= key_hi) { last += half + 1; n -= half + 1; } else n = half;
            }
            row(b, last);
        }
    }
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
