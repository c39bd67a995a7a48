// The force and torque the fluid exerts on each obstacle: the reaction to the boundary terms of
// the step last taken (effects.hpp: accumulate_boundary_force; moving_obstacles.hpp: moving_force),
// summed over the obstacle's boundary particles. Computed on the host, on demand, from the fluid
// as that step's force pass saw it (its sorted start state, densities and pressures), by one
// function compiled once (cpp/src/obstacle_loads.cpp) for both backends: the same state gives the
// same bits. The force on fluid particle i from boundary particle b is m / rho_i times the pair's
// force density; the body feels its opposite, F = -sum_ib m / rho_i f_ib, and the torque about the
// scene's origin T = -sum_ib x_b x (m / rho_i f_ib), x_b where the step saw the boundary particle.
#pragma once

#include <cstddef>
#include <vector>

#include "boundary.hpp"
#include "obstacle_set.hpp"

namespace sphcore {

// The fluid as the last step's force pass saw it, in its sorted order.
template <class Real>
struct FluidSnapshot {
    const Real *x, *y, *z, *vx, *vy, *vz, *pressure, *inv_rho;
    std::size_t n;
};

// 6 numbers an obstacle (force x, y, z [N], torque about the origin x, y, z [N m]), in double.
// `set` views host copies (its frames: those of the step's start).
template <class Real>
std::vector<double> obstacle_loads(unsigned effects, std::size_t obstacles, const SimParams<Real>& p, const BoundaryParticles<Real>& boundary,
                                   const ObstacleView<Real>& set, const FluidSnapshot<Real>& fluid);

}  // namespace sphcore
