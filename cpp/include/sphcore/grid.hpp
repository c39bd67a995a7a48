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
