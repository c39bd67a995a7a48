// The obstacles' boundary particles (effects.hpp: obstacles) as both backends keep them: sorted
// once by grid column like the fluid (grid.hpp: by (column, given index)), with their own column
// starts over the same grid (cell_list.hpp, in the fluid's layout), and each one's Psi_b / m. Built on the host, in the same arithmetic
// for both backends. The boundary particles do not move.
#pragma once

#include <algorithm>
#include <cstddef>
#include <numeric>
#include <stdexcept>
#include <vector>

#include "cell_list.hpp"

namespace sphcore {

template <class Real>
struct BoundaryParticles {
    std::vector<Real> x, y, z, psi_over_m;  // sorted by (column, given index)
    CellList cells;                          // their column starts, in the fluid's layout
    std::size_t size() const { return x.size(); }
};

template <class Real>
BoundaryParticles<Real> make_boundary(const SceneConfig& s, const SimParams<Real>& p) {
    if (s.boundary_particles.size() % 3 != 0)
        throw std::invalid_argument("boundary_particles must hold 3 coordinates per particle");
    const std::size_t n = s.boundary_particles.size() / 3;
    std::vector<Real> x(n), y(n), z(n);
    std::vector<GridKey> key(n);
    std::vector<std::uint32_t> order(n);
    for (std::size_t b = 0; b < n; ++b) {
        x[b] = Real(s.boundary_particles[3 * b]);
        y[b] = Real(s.boundary_particles[3 * b + 1]);
        z[b] = Real(s.boundary_particles[3 * b + 2]);
        key[b] = sort_key(x[b], y[b], z[b], p);
    }
    BoundaryParticles<Real> out;
    const GridShape g = make_grid_shape(s);
    out.cells = CellList(g, grid_is_tiled(g));
    out.cells.build(key.data(), n, order.data());
    for (const std::uint32_t b : order) {
        out.x.push_back(x[b]);
        out.y.push_back(y[b]);
        out.z.push_back(z[b]);
    }
    // Psi_b = rho0 / sum_k W(x_b - x_k) over the boundary particles (b included), in double
    const KernelCoeffs<double> k = make_kernel_coeffs<double>(s.smoothing_radius);
    out.psi_over_m.resize(n);
    for (std::size_t b = 0; b < n; ++b) {
        int cx, cy, cz;
        cell_of(out.x[b], out.y[b], out.z[b], p, cx, cy, cz);
        double w = 0.0;
        for_each_neighbour_row(cx, cy, cz, p, out.cells.view(), [&](unsigned begin, unsigned end, int) {
            for (unsigned j = begin; j < end; ++j) {
                const double dx = double(out.x[b]) - double(out.x[j]), dy = double(out.y[b]) - double(out.y[j]),
                             dz = double(out.z[b]) - double(out.z[j]);
                w += w_poly6(dx * dx + dy * dy + dz * dz, k);
            }
        });
        out.psi_over_m[b] = Real(s.rest_density / w / s.particle_mass);
    }
    return out;
}

}  // namespace sphcore
