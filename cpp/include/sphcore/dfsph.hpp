// Divergence-free SPH (Bender & Koschier 2015, "Divergence-free smoothed particle hydrodynamics",
// SCA; 2017, IEEE TVCG 23(3)), the pressure solver of scene pressure_solver = "dfsph": instead of
// an equation of state, each step solves for the pressures that keep the density at rho0 (and, at
// the step's start, its rate of change at 0). Per-particle stage bodies, shared by both backends.
//
// With grad W_ij = grad_i W_spiky(x_i - x_j) (the seed's pressure kernel, kernels.hpp) and the static
// boundary's gradient gs_i (obstacles' boundary particles: sum_b Psi_b grad W_ib; analytic walls:
// -rho0 push(d) n per face within h, n into the fluid: the gradients of their density shares):
//   g_i = sum_j m grad W_ij + gs_i,  D_i = max(g_i . (g_i + gs_i), 0) + sum_j |m grad W_ij|^2,  alpha_i = 1 / D_i
//   source:  div_i = sum_j m (v_i - v_j) . grad W_ij + v_i . gs_i         (D rho_i / Dt)
//   apply:   v_i -= dt (sum_j m (k_i + k_j) grad W_ij + 2 k_i gs_i)       (k = p / rho^2)
// The boundary stands for fluid at rest beyond it whose pressure mirrors the particle's (k_b = k_i,
// as the equation-of-state solver's walls and boundary particles push: stages.hpp, effects.hpp),
// so a boundary neighbour's pair term m (k_i + k_b) grad W_ib sums to 2 k_i gs_i. With k_i gs_i
// alone (the boundary's pressure 0) a uniform pressure pushed near-wall particles into the wall:
// k_i's own push on i, k_i g_i, nearly vanishes where the density is uniform (g_i ~ 0), so the
// walls held only half the weight a fluid layer's k gives them: the floor's k_i gs_i alone carried
// it, the bottom layer's pressure overshot, particles were clamped onto the walls, and the fluid
// there, its kernel cut off, carried too weak a pressure gradient. Mirrored, the hydrostatic
// pressure holds near its rho0 g d at the bottom and in the interior (bench/NOTES.md, "DFSPH's
// walls: the mirrored pressure").
// D_i is how fast particle i's own k changes its div_i (the max keeps it at least the neighbours'
// share, where a particle's fluid and boundary gradients nearly cancel), so k_i = (what div_i must
// lose) alpha_i / dt solves it for i alone (a Jacobi step; the solves iterate it). (|g_i|^2 in place
// of g_i . (g_i + gs_i), Bender & Koschier's form, undershoots it near walls, where g_i and gs_i
// nearly cancel: a Jacobi step then goes past twice its own correction and diverges.)
//   divergence solve (step start, v): k_i = e_i alpha_i / dt^2,  error e_i / rho0,
//            e_i = max(div_i dt - c max(rho0 - rho_i, 0), 0)  (c: dfsph_recompression, below)
//   density solve (v* = v + dt a_nonpressure): rho*_i = rho_i + dt div_i,
//            k_i = max(rho*_i - rho0, 0) alpha_i / dt^2,  error max(rho*_i - rho0, 0) / rho0
// each until the mean error is at most its tolerance (at least 1 and 2 iterations, at most
// dfsph_max_iterations). Each solve's applied k add up to its pressure kappa_i (p / rho^2), and each
// starts warm (Bender & Koschier 2017; as SPlisHSPlasH does): a first pass keeps half its last
// step's kappa_i where the particle has something to remove (0 elsewhere), which the velocities
// feel before the iterations. Without it a deep tank's pressure would be rebuilt every step by a
// few Jacobi iterations, each reaching one neighbour further from the floor. Both solves' impulses
// act over the step, so the pressure is p_i = rho_i^2 (kappa_i + kappa_v_i) (density, divergence).
// Clamping at 0 keeps the solves from pulling (free surfaces: no tensile pressure). The position
// then moves with the solved velocity: x += dt (v* + u).
// Adaptive steps: the CFL limit takes the solved velocity, the force limit the acceleration without
// pressure. The solves' impulse removes the compression a step starts with within that step, so
// as an acceleration it grows as 1 / dt^2: fed to the force limit it shortened the next step, whose
// impulse then grew again: the steps collapsed and particles were thrown off (bench/NOTES.md, "DFSPH:
// what its solves cost, and what it took to make them stable").
//
// Why the spiky gradient, not the poly6 density's own: poly6's gradient vanishes as r -> 0, so a
// pair that comes close has a tiny D_i and a huge alpha_i, and its k then kicks the neighbours at
// ordinary distances apart: isolated particles are thrown off, and states go non-finite. The spiky gradient is largest close up (as in position-based
// fluids, which pair it with the poly6 density too); the walls' gs stays the gradient of their
// poly6 density share.
//
// The mean errors are summed in fixed point (kErrorScale units, 64-bit integers): a sum of integers
// does not depend on its order, so both backends stop after the same iteration.
#pragma once

#include <cstdint>

#include "kernels.hpp"
#include "params.hpp"
#include "stages.hpp"

namespace sphcore {

// Factor pass: the fluid neighbour j's terms of g_i and of sum |m grad W_ij|^2.
template <class Real>
SPH_HD inline void accumulate_dfsph_factor(Real& gx, Real& gy, Real& gz, Real& g2, Real dx, Real dy, Real dz,
                                           const SimParams<Real>& p) {
    const Real r2 = norm2(dx, dy, dz);
    const Real s = p.mass * grad_spiky_over_r(r2, sph_sqrt(r2), p.kernel);
    const Real ax = s * dx, ay = s * dy, az = s * dz;
    gx += ax;
    gy += ay;
    gz += az;
    g2 = sph_fma(ax, ax, sph_fma(ay, ay, sph_fma(az, az, g2)));
}

// The boundary particle b's term of gs_i ((dx, dy, dz) = x_i - x_b).
template <class Real>
SPH_HD inline void accumulate_boundary_gradient(Real& gx, Real& gy, Real& gz, Real dx, Real dy, Real dz, Real psi_over_m,
                                                const SimParams<Real>& p) {
    const Real r2 = norm2(dx, dy, dz);
    const Real s = psi_over_m * p.mass * grad_spiky_over_r(r2, sph_sqrt(r2), p.kernel);
    gx = sph_fma(s, dx, gx);
    gy = sph_fma(s, dy, gy);
    gz = sph_fma(s, dz, gz);
}

// gs_i: the boundary particles' sum (bx, by, bz) and, with analytic walls, the faces' gradients.
template <class Real>
SPH_HD inline Vec3<Real> static_gradient(Vec3<Real> boundary_sum, Vec3<Real> x, const SimParams<Real>& p) {
    Real g[3] = {boundary_sum.x, boundary_sum.y, boundary_sum.z};
    if (p.analytic_walls)
        for_each_near_wall(x, p, [&](Real d, int axis, Real sign) {
            g[axis] = sph_fma(-sign * p.rest_density, wall_push(d, p), g[axis]);
        });
    return {g[0], g[1], g[2]};
}

// alpha_i = 1 / D_i from the fluid sums (g_fluid, g2) and gs_i; 0 for a particle without a
// neighbourhood (D_i below p.dfsph_min_denominator), which the solves then leave alone.
template <class Real>
SPH_HD inline Real dfsph_alpha(Vec3<Real> g_fluid, Real g2, Vec3<Real> gs, const SimParams<Real>& p) {
    const Real gx = g_fluid.x + gs.x, gy = g_fluid.y + gs.y, gz = g_fluid.z + gs.z;
    const Real own = sph_fma(gx, gx + gs.x, sph_fma(gy, gy + gs.y, gz * (gz + gs.z)));  // g_i . (g_i + gs_i)
    const Real d = (own > Real(0) ? own : Real(0)) + g2;
    return d > p.dfsph_min_denominator ? Real(1) / d : Real(0);
}

// Source pass: the fluid neighbour j's term of div_i ((dvx, dvy, dvz) = v_i - v_j).
template <class Real>
SPH_HD inline void accumulate_dfsph_divergence(Real& div, Real dx, Real dy, Real dz, Real dvx, Real dvy, Real dvz,
                                               const SimParams<Real>& p) {
    const Real r2 = norm2(dx, dy, dz);
    const Real s = p.mass * grad_spiky_over_r(r2, sph_sqrt(r2), p.kernel);
    div = sph_fma(s, dot3(dx, dy, dz, dvx, dvy, dvz), div);
}

// Apply pass: the fluid neighbour j's term of sum_j m (k_i + k_j) grad W_ij.
template <class Real>
SPH_HD inline void accumulate_dfsph_pressure(Real& ax, Real& ay, Real& az, Real dx, Real dy, Real dz, Real k_sum,
                                             const SimParams<Real>& p) {
    const Real r2 = norm2(dx, dy, dz);
    const Real s = p.mass * k_sum * grad_spiky_over_r(r2, sph_sqrt(r2), p.kernel);
    ax = sph_fma(s, dx, ax);
    ay = sph_fma(s, dy, ay);
    az = sph_fma(s, dz, az);
}

// The two solves.
enum class DfsphSolve { Divergence, Density };

// A source pass's result for particle i: its k_i, and its error in kErrorScale units.
template <class Real>
struct DfsphSource {
    Real k;
    std::uint64_t error;
};

// Mean errors in fixed point: units of 2^-32 (an error is capped at 1, so 2^31 particles fit).
constexpr double kErrorScale = 4294967296.0;
template <class Real>
SPH_HD inline std::uint64_t error_units(Real e) {
    const double c = double(e) < 1.0 ? double(e) : 1.0;
    return static_cast<std::uint64_t>(c * kErrorScale);  // e >= 0: truncation is the floor
}
// Whether a solve stops after `iterations` applied, with `error_sum` (units) over n particles.
template <class Real>
SPH_HD inline bool dfsph_done(DfsphSolve solve, int iterations, std::uint64_t error_sum, std::uint64_t n,
                              const SimParams<Real>& p) {
    if (iterations >= p.dfsph_max_iterations) return true;
    if (iterations < (solve == DfsphSolve::Density ? 2 : 1)) return false;
    const double tolerance = double(solve == DfsphSolve::Density ? p.dfsph_density_tolerance : p.dfsph_divergence_tolerance);
    return double(error_sum) <= tolerance * kErrorScale * double(n);
}
// The mean error a sum of units stands for.
inline double mean_error(std::uint64_t error_sum, std::uint64_t n) { return n ? double(error_sum) / kErrorScale / double(n) : 0.0; }

// What a solve must remove from particle i (>= 0): the density gained over the step beyond the
// share c of its deficit below rho0 it may regain (c = dfsph_recompression), or the predicted
// compression. From its fluid sum div, velocity v_i, gs_i, density rho_i and dt.
// Why the share: the density solve only pushes, and where it pushed a particle below rho0, a
// divergence solve that removes every density gain (c = 0) keeps it there, so the fluid stayed
// expanded (a resting tank stood too deep at tight tolerances); the whole deficit (c = 1) let
// particles that fall onto the bulk from below rho0 gain it unchecked, and a deep resting tank
// erupted from the lattice. The default c = 0.03 lies between, chosen on resting tanks of several
// depths and starts (bench/NOTES.md, "DFSPH: what its solves cost, and what it took to make them
// stable").
template <class Real>
SPH_HD inline Real dfsph_excess(DfsphSolve solve, Real div, Vec3<Real> v, Vec3<Real> gs, Real rho, Real dt,
                                const SimParams<Real>& p) {
    div = sph_fma(v.x, gs.x, sph_fma(v.y, gs.y, sph_fma(v.z, gs.z, div)));
    const Real deficit = p.rest_density - rho;
    const Real excess = solve == DfsphSolve::Divergence
                            ? sph_fma(div, dt, deficit > Real(0) ? -p.dfsph_recompression * deficit : Real(0))
                            : sph_fma(dt, div, rho) - p.rest_density;
    return excess > Real(0) ? excess : Real(0);
}

// Finishes particle i's source pass: its k and error, from dfsph_excess and alpha_i.
template <class Real>
SPH_HD inline DfsphSource<Real> dfsph_source(Real excess, Real alpha, Real dt, const SimParams<Real>& p) {
    return {excess * alpha / (dt * dt), error_units(excess / p.rest_density)};
}

// Finishes particle i's warm-start pass: the kappa_i its solve starts from, of its last step's.
template <class Real>
SPH_HD inline Real dfsph_warm_kappa(Real excess, Real kappa) {
    return excess > Real(0) ? Real(0.5) * kappa : Real(0);
}

// Finishes particle i's apply pass: v_i -= dt (fluid sum a + 2 k_i gs_i) (the static boundary's
// mirrored pressure, k_b = k_i: the header's comment).
template <class Real>
SPH_HD inline Vec3<Real> dfsph_apply(Vec3<Real> v, Vec3<Real> a, Real k, Vec3<Real> gs, Real dt) {
    const Real k2 = k + k;
    return {v.x - dt * sph_fma(k2, gs.x, a.x), v.y - dt * sph_fma(k2, gs.y, a.y), v.z - dt * sph_fma(k2, gs.z, a.z)};
}

}  // namespace sphcore
