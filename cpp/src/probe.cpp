#include "sphcore/probe.hpp"

#include <algorithm>

#include "sphcore/cell_list.hpp"
#include "sphcore/kernels.hpp"

namespace sphcore {

template <class Real>
void probe_kernels(const SceneConfig& scene, const double* r, std::size_t n, double* w, double* grad_over_r,
                   double* lap, double* cohesion_over_r_out) {
    const KernelCoeffs<Real> k = make_kernel_coeffs<Real>(scene.smoothing_radius);
    for (std::size_t i = 0; i < n; ++i) {
        const Real ri = Real(r[i]), r2 = ri * ri;
        w[i] = double(w_poly6(r2, k));
        grad_over_r[i] = double(grad_spiky_over_r(r2, ri, k));
        lap[i] = double(lap_viscosity(r2, ri, k));
        cohesion_over_r_out[i] = double(cohesion_over_r(r2, ri, k));
    }
}

template <class Real>
std::vector<std::uint32_t> probe_grid_pairs(const SceneConfig& scene, const double* positions, std::size_t n,
                                            bool pruned) {
    const SimParams<Real> p = make_params<Real>(scene);
    const GridShape g = make_grid_shape(scene);
    CellList cells(g, grid_is_tiled(g));
    std::vector<Real> x(n), y(n), z(n);
    std::vector<GridKey> key(n);
    std::vector<std::uint32_t> order(n);
    for (std::size_t i = 0; i < n; ++i) {
        x[i] = Real(positions[3 * i]); y[i] = Real(positions[3 * i + 1]); z[i] = Real(positions[3 * i + 2]);
        key[i] = sort_key(x[i], y[i], z[i], p);
    }
    cells.build(key.data(), n, order.data());
    const CellStarts start = cells.view();
    std::vector<std::uint32_t> pairs;
    for (std::size_t s = 0; s < n; ++s) {
        const unsigned i = order[s];
        auto visit = [&](unsigned b, unsigned e, int) {
            for (unsigned t = b; t < e; ++t) {
                const unsigned j = order[t];
                if (i < j && norm2(x[i] - x[j], y[i] - y[j], z[i] - z[j]) < p.kernel.h2) {
                    pairs.push_back(i);
                    pairs.push_back(j);
                }
            }
        };
        if (pruned) {
            for_each_pruned_row(x[i], y[i], z[i], p, start, visit);
        } else {
            int cx, cy, cz;
            cell_of(x[i], y[i], z[i], p, cx, cy, cz);
            for_each_neighbour_row(cx, cy, cz, p, start, visit);
        }
    }
    return pairs;
}

void probe_sin_cos_deg(const double* degrees, std::size_t n, double* s, double* c) {
    for (std::size_t i = 0; i < n; ++i) sin_cos_deg(degrees[i], s[i], c[i]);
}

void probe_body_pose(const Motion& m, const double* path_table, const double* t, std::size_t n, BodyPose* poses) {
    for (std::size_t i = 0; i < n; ++i) poses[i] = body_pose(m, path_table, t[i]);
}

template void probe_kernels<float>(const SceneConfig&, const double*, std::size_t, double*, double*, double*, double*);
template void probe_kernels<double>(const SceneConfig&, const double*, std::size_t, double*, double*, double*, double*);
template std::vector<std::uint32_t> probe_grid_pairs<float>(const SceneConfig&, const double*, std::size_t, bool);
template std::vector<std::uint32_t> probe_grid_pairs<double>(const SceneConfig&, const double*, std::size_t, bool);

}  // namespace sphcore
