// The obstacles' boundary particles (effects.hpp: obstacles) as both backends keep them: sorted
// once by grid column like the fluid (grid.hpp: by (column, given index)), with their own column
// starts over the same grid (cell_list.hpp, in the fluid's layout), and each one's Psi_b / m. Built on the host, in the same arithmetic
// for both backends. The static obstacles' stay here; the moving ones' go to their bodies' grids
// (obstacle_set.hpp).
#pragma once

#include <algorithm>
#include <cstddef>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include "cell_list.hpp"

namespace sphcore {

template <class Real>
struct BoundaryParticles {
    std::vector<Real> x, y, z, psi_over_m;  // sorted by (column, given index)
    // Psi_b / m of every boundary particle the scene gives, moving obstacles' too, in its order
    // (for the moving obstacles' own grids: obstacle_set.hpp); x .. psi_over_m keep the static ones
    std::vector<Real> psi_over_m_given;
    std::vector<int> obstacle;  // whose each one is (scene.boundary_obstacle; -1: the walls' or not told)
    CellList cells;                          // their column starts, in the fluid's layout
    std::size_t size() const { return x.size(); }
};

template <class Real>
BoundaryParticles<Real> make_boundary(const SceneConfig& s, const SimParams<Real>& p) {
    if (s.boundary_particles.size() % 3 != 0)
        throw std::invalid_argument("boundary_particles must hold 3 coordinates per particle");
    const std::size_t n = s.boundary_particles.size() / 3;
    if (!s.boundary_obstacle.empty() && s.boundary_obstacle.size() != n)
        throw std::invalid_argument("boundary_obstacle must name one obstacle (or -1) per boundary particle");
    for (const int o : s.boundary_obstacle)
        if (o < -1 || o >= int(s.obstacles.size()))
            throw std::invalid_argument("boundary_obstacle names obstacle " + std::to_string(o) + " of " +
                                        std::to_string(s.obstacles.size()));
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
    for (std::size_t b = 0; b < n; ++b) out.obstacle.push_back(s.boundary_obstacle.empty() ? -1 : s.boundary_obstacle[order[b]]);
    out.psi_over_m_given.resize(n);
    for (std::size_t b = 0; b < n; ++b) out.psi_over_m_given[order[b]] = out.psi_over_m[b];
    // a moving obstacle's particles weigh as at rest (its Psi_b, among all boundary particles, is
    // that of the scene's placement) but leave the static set: they move with their body
    const auto moves = [&](std::uint32_t given) {
        if (s.boundary_obstacle.empty()) return false;
        const int o = s.boundary_obstacle[given];
        return o >= 0 && s.obstacles[std::size_t(o)].motion.kind != kMotionNone;
    };
    bool any = false;
    for (std::size_t b = 0; b < n && !any; ++b) any = moves(std::uint32_t(b));
    if (!any) return out;
    BoundaryParticles<Real> kept;
    kept.psi_over_m_given = out.psi_over_m_given;
    std::vector<GridKey> kept_keys;
    for (std::size_t b = 0; b < n; ++b) {
        if (moves(order[b])) continue;
        kept.x.push_back(out.x[b]);
        kept.y.push_back(out.y[b]);
        kept.z.push_back(out.z[b]);
        kept.psi_over_m.push_back(out.psi_over_m[b]);
        kept.obstacle.push_back(out.obstacle[b]);
        kept_keys.push_back(key[order[b]]);
    }
    std::vector<std::uint32_t> kept_order(kept_keys.size());
    kept.cells = CellList(g, grid_is_tiled(g));
    kept.cells.build(kept_keys.data(), kept_keys.size(), kept_order.data());  // already in order: kept_order is 0, 1, ...
    return kept;
}

}  // namespace sphcore
