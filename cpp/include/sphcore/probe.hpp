// Test probes: the kernels and the neighbour grid evaluated on their own, so that tests can
// hold them against independent references (quadrature, finite differences, brute force).
#pragma once

#include <cstdint>
#include <vector>

#include "motion.hpp"
#include "params.hpp"

namespace sphcore {

// W_poly6, the spiky gradient factor (grad W = factor * r_vec), lap W_viscosity and the cohesion
// kernel over r at each r.
template <class Real>
void probe_kernels(const SceneConfig& scene, const double* r, std::size_t n, double* w, double* grad_over_r,
                   double* lap, double* cohesion_over_r);

// All pairs (i < j) with |x_i - x_j| < h found through the grid's neighbourhood rows, after the
// backends' sort by (column, id); `pruned` searches the pruned rows (as the CUDA kernels do).
template <class Real>
std::vector<std::uint32_t> probe_grid_pairs(const SceneConfig& scene, const double* positions, std::size_t n,
                                            bool pruned);

// sin and cos of each angle in degrees by motion.hpp's sin_cos_deg, and a body's pose by its
// body_pose, compiled with the backends' flags (no contraction), as the backends evaluate them.
void probe_sin_cos_deg(const double* degrees, std::size_t n, double* s, double* c);
void probe_body_pose(const Motion& m, const double* path_table, const double* t, std::size_t n, BodyPose* poses);

}  // namespace sphcore
