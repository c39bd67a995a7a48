// Per-particle stage bodies of the starting point's method (Mueller et al. 2003), written once
// and called by the CPU loops and the CUDA kernels alike. The backends differ only in how they
// iterate particles and neighbours (grid.hpp); the physics is all here.
//
//   rho_i = sum_j m W_poly6(r_ij, h)                      (j = i included)
//   p_i   = k (rho_i - rho0)
//   F_i   = - sum_{j!=i} m (p_i + p_j) / (2 rho_j) grad W_spiky(r_ij, h)
//           + mu sum_{j!=i} m (v_j - v_i) / rho_j lap W_viscosity(r_ij, h)
//           - rho_i sum_{j!=i} m Pi_ij grad W_spiky(r_ij, h)      (artificial viscosity, optional)
//           + rho_i (surface tension's cohesion and curvature terms)  (optional; effects.hpp)
//           + rho_i g
//   a_i = F_i / rho_i ;  v += a dt ;  x += (v + u_i) dt    (symplectic Euler; u_i: XSPH, optional)
//   walls: a particle past a face is put on it, its normal velocity times wall_damping; with
//   analytic walls also their share of the density and their pressure's push (below).
//
// Both backends visit neighbours in the same order (grid.hpp) and accumulate with these
// functions, so their sums round identically (config.hpp).
#pragma once

#include "effects.hpp"
#include "kernels.hpp"
#include "moving_obstacles.hpp"
#include "params.hpp"

namespace sphcore {

// Density sum: accumulate W_poly6's shape over neighbours, then scale by the (uniform) mass and
// poly6's constant once (density_of). The term and its addition apart (here and for the forces
// below), for loops that compute a particle's terms on many threads at once and add them up in
// order on one (CUDA's warp layout): the same operations, the same bits.
template <class Real>
SPH_HD inline Real density_term_of_gap(Real gap, const SimParams<Real>&) {  // gap: support_gap
    return poly6_shape_of_gap(gap);
}
template <class Real>
SPH_HD inline Real density_term(Real r2, const SimParams<Real>& p) {
    return density_term_of_gap(support_gap(r2, p.kernel), p);
}
template <class Real>
SPH_HD inline void add_density_term(Real& w_sum, Real term) {
    w_sum += term;
}
template <class Real>
SPH_HD inline void accumulate_density(Real& w_sum, Real r2, const SimParams<Real>& p) {
    add_density_term(w_sum, density_term(r2, p));
}

// Walls as a continuum (scene wall_boundary = "analytic"; a semi-analytic wall after Kulasegaram et
// al. 2004 and Ferrand et al. 2013, for the box's plane faces). A face at distance d < h stands for
// fluid at rest density filling the half-space beyond it. Its share of the poly6 sum is rho0 phi(d),
//   phi(d) = (pi K / 4) int_d^h (h^2 - z^2)^4 dz = (315/256) (128/315 - G(d/h)),  K = 315 / (64 pi h^9),
//   G(u) = u - 4 u^3 / 3 + 6 u^5 / 5 - 4 u^7 / 7 + u^9 / 9             (phi(0) = 1/2, phi(h) = 0)
// (the poly6 weight of a plane at distance z is (pi K / 4) (h^2 - z^2)^4; -dphi/dd = wall_push, the
// gradient of the walls' share that DFSPH's solves take: dfsph.hpp). Where the particle's p_i > 0
// (no pull), that fluid pushes as the pair sum -sum_b m_b F(p_i, p_b) grad W_spiky of the pressure
// force's own form (F: its factor, effects.hpp) would, as an integral over the half-space, with
// the pressure p_b(x) = p_i + grad p . (x - x_i) of fluid at rest in that form (Adami, Hu & Adams
// 2012, J. Comput. Phys. 231, extrapolate the wall pressure likewise): grad p = rho_i g / c, c = 1/2
// for the seed's form (half the gradient) and rho_i / rho0 for Monaghan's. With u = d / h and n into
// the fluid, t along the face:
//   p_i's part:     F(p_i, p_i) rho0 P(u) n,   P(u) = int grad W_spiky = (3 / (2 h)) (1 - u)^4 (1 + 4u)
//   the gradient's: -rho_i (N(u) (g.n) n + T(u) g_t), with the moments of grad W_spiky
//                   N(u) = (1 - u)^4 (10u^2 + 4u + 1) / 2 (normal), T(u) = (1 - u)^5 (2u + 1) / 2
//                   (tangential), each 1/2 at the face: the half-space's share of the weight that
//                   the fluid around a particle at rest holds up.
// So a uniform pressure pushes a particle beside a wall as the fluid it stands for would (with
// poly6's gradient in P, as before, a particle at the face was pulled in by 0.27 p / h), and the
// fluid within h of a side wall is held up as in the bulk: with p_b = p_i the pressure's rise below
// it was missing from its support, and a resting tank kept rolling, sinking at the side walls
// (bench/NOTES.md, "DFSPH's walls: the mirrored pressure", compares the parts).
template <class Real>
SPH_HD inline Real wall_fill(Real d, const SimParams<Real>& p) {
    const Real u = d * p.wall_inv_h;
    if (!(u < Real(1))) return Real(0);
    const Real u2 = u * u;
    const Real g = u * (Real(1) + u2 * (Real(-4.0 / 3.0) + u2 * (Real(6.0 / 5.0) + u2 * (Real(-4.0 / 7.0) + u2 * Real(1.0 / 9.0)))));
    return Real(315.0 / 256.0) * (Real(128.0 / 315.0) - g);
}
template <class Real>
SPH_HD inline Real wall_push(Real d, const SimParams<Real>& p) {  // -dphi/dd
    const Real u = d * p.wall_inv_h;
    if (!(u < Real(1))) return Real(0);
    const Real a = Real(1) - u * u, a2 = a * a;
    return Real(315.0 / 256.0) * p.wall_inv_h * a2 * a2;
}
// The spiky gradient's integrals over the half-space beyond a face at distance d (above): P, N, T.
template <class Real>
struct WallMoments {
    Real push, normal, tangential;
};
template <class Real>
SPH_HD inline WallMoments<Real> wall_moments(Real d, const SimParams<Real>& p) {
    const Real u = d * p.wall_inv_h;
    if (!(u < Real(1))) return {Real(0), Real(0), Real(0)};
    const Real a = Real(1) - u, a2 = a * a, a4 = a2 * a2;
    return {Real(1.5) * p.wall_inv_h * a4 * sph_fma(Real(4), u, Real(1)),
            Real(0.5) * a4 * sph_fma(u, sph_fma(Real(10), u, Real(4)), Real(1)),
            Real(0.5) * a4 * a * sph_fma(Real(2), u, Real(1))};
}

// Calls face(d, axis, sign) for each face of the box within h of x (d >= 0: distance, sign: +1 for
// a lower face, whose inward normal is +axis, -1 for an upper one).
template <class Real, class FaceFn>
SPH_HD inline void for_each_near_wall(Vec3<Real> x, const SimParams<Real>& p, FaceFn&& face) {
    const Real xs[3] = {x.x, x.y, x.z};
    const Real lo[3] = {p.box_min.x, p.box_min.y, p.box_min.z}, hi[3] = {p.box_max.x, p.box_max.y, p.box_max.z};
    for (int a = 0; a < 3; ++a) {
        const Real below = xs[a] - lo[a], above = hi[a] - xs[a];
        if (below < p.kernel.h) face(below > Real(0) ? below : Real(0), a, Real(1));
        if (above < p.kernel.h) face(above > Real(0) ? above : Real(0), a, Real(-1));
    }
}

// The density from the neighbour sum (of poly6's shape: density_term), and with analytic walls the
// faces' share.
template <class Real>
SPH_HD inline Real density_of(Real w_sum, Vec3<Real> x, const SimParams<Real>& p) {
    Real rho = p.mass * p.kernel.poly6 * w_sum;
    if (p.analytic_walls)
        for_each_near_wall(x, p, [&](Real d, int, Real) { rho = sph_fma(p.rest_density, wall_fill(d, p), rho); });
    return rho;
}

// Equation of state: the seed's linear p = k (rho - rho0), or (scene equation_of_state = "tait")
// Tait's p = B ((rho / rho0)^7 - 1), B = rho0 c0^2 / 7 (Monaghan 1994; Becker & Teschner 2007),
// whose stiffness grows with compression: c0 = v_max / sqrt(eta) keeps the density error near eta.
// With clamp_negative_pressure, no negative (tensile) pressure: particles below rest density then
// feel no pull, which suppresses the tensile instability's clumping at free surfaces at the price
// of surface cohesion. (A per-particle choice, not a pair term: it costs the inner loops nothing.)
// A pressure solver without an equation of state (pressure_solver.hpp; DFSPH) sets the pressure
// itself: until it does, the pressure is 0 and the force pass runs without it.
template <class Real>
SPH_HD inline Real pressure_of(Real rho, const SimParams<Real>& p) {
    if (p.solves_pressure) return Real(0);
    Real pressure;
    if (p.tait_b > Real(0)) {
        const Real q = rho / p.rest_density, q2 = q * q, q4 = q2 * q2;
        pressure = p.tait_b * (q4 * q2 * q - Real(1));
    } else {
        pressure = p.gas_constant * (rho - p.rest_density);
    }
    return (p.clamp_negative_pressure && pressure < Real(0)) ? Real(0) : pressure;
}

// The force density on particle i from neighbour j, as the factors and the vectors they scale, which
// add_force_term adds in this order: viscosity's factor of (v_j - v_i); the pressure's of x_i - x_j
// (with artificial viscosity's pressure-like term); surface tension's of its own vector; and with
// XSPH its factor of (v_j - v_i), into the velocity correction u.
//   (dx, dy, dz) = x_i - x_j, (dvx, dvy, dvz) = v_j - v_i, (dnx, dny, dnz) = n_i - n_j (surface
//   tension's normals; ignored without it), p_i, p_j the pressures, inv_rho_i = 1 / rho_i, inv_rho_j = 1 / rho_j.
// j = i (or a coincident j) adds nothing: dx = 0 gives no pressure term and dv = 0 no viscous
// one, so the loops need no j != i test. (Scalars, not Vec3: GCC's SIMD loops vectorise these.)
template <class Real>
struct ForceTerm {
    Real viscous, dvx, dvy, dvz;
    Real pressure, dx, dy, dz;
    Real tension, tx, ty, tz;
    Real xsph;
};

template <unsigned Effects, class Real>
SPH_HD inline ForceTerm<Real> force_term(Real dx, Real dy, Real dz, Real dvx, Real dvy, Real dvz, Real dnx, Real dny,
                                         Real dnz, Real p_i, Real p_j, Real inv_rho_i, Real inv_rho_j,
                                         const SimParams<Real>& p) {
    ForceTerm<Real> t{};  // the effects' unused parts stay 0
    const Real r2 = norm2(dx, dy, dz);
    const Real r = sph_sqrt(r2);
    Real pressure_like = pressure_factor<Effects>(p_i, p_j, inv_rho_i, inv_rho_j);
    if constexpr (has(Effects, kArtificialViscosity))
        pressure_like += artificial_viscosity(dot3(dx, dy, dz, dvx, dvy, dvz), r2, inv_rho_i, inv_rho_j, p);
    // -m pressure_like grad W_spiky, the kernel's constant folded into m's (params.hpp)
    t.pressure = pressure_like * (p.pair_pressure_scale * spiky_shape_over_r(r2, r, p.kernel));
    t.dx = dx, t.dy = dy, t.dz = dz;
    t.dvx = dvx, t.dvy = dvy, t.dvz = dvz;
    // viscosity's force density, mu m (v_j - v_i) / rho_j lap W_viscosity, as the factor of v_j - v_i
    if constexpr (has(Effects, kViscosity)) t.viscous = p.pair_viscous_scale * inv_rho_j * viscosity_shape(r2, r, p.kernel);
    if constexpr (has(Effects, kSurfaceTension))
        surface_tension_term(t.tension, t.tx, t.ty, t.tz, dx, dy, dz, dnx, dny, dnz, r2, r, inv_rho_i, inv_rho_j, p);
    if constexpr (has(Effects, kXsph)) t.xsph = xsph_factor(r2, inv_rho_i, inv_rho_j, p);
    return t;
}

template <unsigned Effects, class Real>
SPH_HD inline void add_force_term(Real& fx, Real& fy, Real& fz, Real& ux, Real& uy, Real& uz, const ForceTerm<Real>& t) {
    if constexpr (has(Effects, kViscosity)) {
        fx = sph_fma(t.viscous, t.dvx, fx);
        fy = sph_fma(t.viscous, t.dvy, fy);
        fz = sph_fma(t.viscous, t.dvz, fz);
    }
    fx = sph_fma(t.pressure, t.dx, fx);
    fy = sph_fma(t.pressure, t.dy, fy);
    fz = sph_fma(t.pressure, t.dz, fz);
    if constexpr (has(Effects, kSurfaceTension)) {
        fx = sph_fma(t.tension, t.tx, fx);
        fy = sph_fma(t.tension, t.ty, fy);
        fz = sph_fma(t.tension, t.tz, fz);
    }
    if constexpr (has(Effects, kXsph)) {
        ux = sph_fma(t.xsph, t.dvx, ux);
        uy = sph_fma(t.xsph, t.dvy, uy);
        uz = sph_fma(t.xsph, t.dvz, uz);
    }
}

// Adds to (fx, fy, fz) the force density on particle i from neighbour j (force_term's), and with
// XSPH its velocity correction to (ux, uy, uz).
template <unsigned Effects, class Real>
SPH_HD inline void accumulate_force(Real& fx, Real& fy, Real& fz, Real& ux, Real& uy, Real& uz, Real dx, Real dy,
                                    Real dz, Real dvx, Real dvy, Real dvz, Real dnx, Real dny, Real dnz, Real p_i,
                                    Real p_j, Real inv_rho_i, Real inv_rho_j, const SimParams<Real>& p) {
    add_force_term<Effects>(fx, fy, fz, ux, uy, uz,
                            force_term<Effects>(dx, dy, dz, dvx, dvy, dvz, dnx, dny, dnz, p_i, p_j, inv_rho_i, inv_rho_j, p));
}

// Acceleration from the summed force density (gravity's force rho_i g gives a = g), with analytic
// walls their push on a particle at x with pressure pressure_i: the fluid at rest beyond a face
// (wall_fill's comment) in the pressure force's form. With a solved pressure (DFSPH) the walls' p_i
// part is the solves' (2 k_i gs_i, dfsph.hpp), and this pass, before them, takes the share of the
// weight the faces hold up: without it the fluid beside the side walls sinks and the middle rises,
// a resting tank rolling as with the equation of state (bench/NOTES.md, "DFSPH's walls: the
// mirrored pressure").
template <unsigned Effects, class Real>
SPH_HD inline Vec3<Real> acceleration(Vec3<Real> force, Vec3<Real> x, Real pressure_i, Real inv_rho_i,
                                      const SimParams<Real>& p) {
    // pressed against the walls: p_i > 0, or with a solved pressure (none before its solves)
    // rho_i > rho0, which is the same test for an equation of state
    const Real inv_rho0 = Real(1) / p.rest_density;
    if (p.analytic_walls && (pressure_i > Real(0) || (p.solves_pressure && inv_rho_i < inv_rho0))) {
        const Real mirrored = pressure_factor<Effects>(pressure_i, pressure_i, inv_rho_i, inv_rho0) * p.rest_density;
        const Real g[3] = {p.gravity.x, p.gravity.y, p.gravity.z};
        Real f[3] = {force.x, force.y, force.z}, held[3] = {0, 0, 0};  // held: the share of g the faces hold up
        for_each_near_wall(x, p, [&](Real d, int axis, Real sign) {
            const WallMoments<Real> m = wall_moments(d, p);
            for (int b = 0; b < 3; ++b) held[b] = sph_fma(b == axis ? m.normal : m.tangential, g[b], held[b]);
            f[axis] = sph_fma(sign * mirrored, m.push, f[axis]);
        });
        return {sph_fma(f[0], inv_rho_i, p.gravity.x - held[0]), sph_fma(f[1], inv_rho_i, p.gravity.y - held[1]),
                sph_fma(f[2], inv_rho_i, p.gravity.z - held[2])};
    }
    return {sph_fma(force.x, inv_rho_i, p.gravity.x), sph_fma(force.y, inv_rho_i, p.gravity.y),
            sph_fma(force.z, inv_rho_i, p.gravity.z)};
}

// Box walls on one axis: put back on the face, normal velocity times wall_damping.
template <class Real>
SPH_HD inline void wall_axis(Real& x, Real& v, Real lo, Real hi, Real damping) {
    if (x < lo) { x = lo; v *= damping; }
    if (x > hi) { x = hi; v *= damping; }
}

// The box walls (when the scene has them), before the obstacles: a particle's path then ends
// inside the box, where the obstacles are (validation keeps them there), so a mesh reaching a wall
// meets every path that crosses it, even one that would have left the box at the corner they make.
// The obstacles never put a particle outside the box: a box's or a sphere's surface lies in it,
// and a mesh stops a path between two points of the box.
template <class Real>
SPH_HD inline void walls(Vec3<Real>& x, Vec3<Real>& v, const SimParams<Real>& p) {
    if (!p.walls) return;
    wall_axis(x.x, v.x, p.box_min.x, p.box_max.x, p.wall_damping);
    wall_axis(x.y, v.y, p.box_min.y, p.box_max.y, p.wall_damping);
    wall_axis(x.z, v.z, p.box_min.z, p.box_max.z, p.wall_damping);
}

// The velocity's half of a step: v + dt a (also DFSPH's v*, the velocity without pressure).
template <class Real>
SPH_HD inline Vec3<Real> kick(Vec3<Real> v, Vec3<Real> a, Real dt) {
    return {sph_fma(dt, a.x, v.x), sph_fma(dt, a.y, v.y), sph_fma(dt, a.z, v.z)};
}

// The position's half of a step: x moves with v + u (u: XSPH's correction, 0 without it) for dt,
// then the walls and the obstacles (effects.hpp) act. (DFSPH's steps end with this alone.)
template <unsigned Effects, class Real>
SPH_HD inline void drift(Vec3<Real>& x, Vec3<Real>& v, Vec3<Real> u, Real dt, const SimParams<Real>& p) {
    const Vec3<Real> x_start = x;
    x = {sph_fma(dt, v.x + u.x, x.x), sph_fma(dt, v.y + u.y, x.y), sph_fma(dt, v.z + u.z, x.z)};
    walls(x, v, p);
    if constexpr (has(Effects, kObstacles))
        keep_out_of_obstacles<has(Effects, kMeshesOrMotion)>(x_start, x, v, p);
}

// Symplectic Euler step of dt: the velocity first, then the drift with it.
template <unsigned Effects, class Real>
SPH_HD inline void integrate(Vec3<Real>& x, Vec3<Real>& v, Vec3<Real> a, Vec3<Real> u, Real dt,
                             const SimParams<Real>& p) {
    v = kick(v, a, dt);
    drift<Effects>(x, v, u, dt, p);
}

// Time-step limits (Monaghan 1992, Annu. Rev. Astron. Astrophys. 30; Monaghan 2005, Rep. Prog. Phys. 68,
// sec. 10), from the largest squared speed and acceleration over the particles:
//   CFL      dt <= cfl_factor h / (c (1 + 1.2 alpha) + v_max),  c = sqrt(k), the linear EOS's speed
//            of sound, alpha the artificial viscosity (Monaghan 1992, eq. 4.12 with beta = 0)
//   viscous  dt <= viscous_factor h^2 rho0 / mu  (h^2 / nu; none without viscosity)
//   force    dt <= force_factor sqrt(h / a_max)  (none while nothing accelerates)
// The step is the smallest of them and of dt_max; `limiter` says which set it.
enum StepLimiter : int { kLimitMax = 0, kLimitCfl = 1, kLimitViscous = 2, kLimitForce = 3, kLimitOutput = 4 };
constexpr const char* kStepLimiterNames[5] = {"time_step", "cfl", "viscous", "force", "output time"};

template <class Real>
SPH_HD inline Real step_limit(Real v2max, Real a2max, Real dt_max, const SimParams<Real>& p, int& limiter) {
    const Real h = p.kernel.h;
    Real dt = dt_max;
    limiter = kLimitMax;
    const Real cfl = p.cfl_factor * h / (p.cfl_sound_speed + sph_sqrt(v2max));
    if (cfl < dt) { dt = cfl; limiter = kLimitCfl; }
    if (p.viscosity > Real(0)) {
        const Real viscous = p.viscous_factor * h * h * p.rest_density / p.viscosity;
        if (viscous < dt) { dt = viscous; limiter = kLimitViscous; }
    }
    if (a2max > Real(0)) {
        const Real force = p.force_factor * sph_sqrt(h / sph_sqrt(a2max));
        if (force < dt) { dt = force; limiter = kLimitForce; }
    }
    return dt;
}

// What the first adaptive step is set from: the given state's largest squared speed, and gravity
// standing in for the accelerations no force pass has computed yet.
template <class Real>
inline void initial_step_maxima(const Real* velocities, std::size_t n, const SimParams<Real>& p, Real& v2max,
                                Real& a2max) {
    v2max = 0;
    for (std::size_t i = 0; i < n; ++i) {
        const Real v2 = norm2(velocities[3 * i], velocities[3 * i + 1], velocities[3 * i + 2]);
        if (v2 > v2max) v2max = v2;
    }
    a2max = dot(p.gravity, p.gravity);
}

// Shortens an adaptive step to land on t_end (advance()): returns true when it takes all that is
// left, and the caller then sets the clock to t_end exactly instead of adding the rounded dt. Where
// more than one step but less than two are left, it takes half, so that the landing step is not a
// sliver: DFSPH's density solve removes the compression a step starts with within that step, at a
// speed of compression / dt, and the slivers left before advance()'s sample times threw particles
// off. No step is then shorter than half its limit, unless
// advance() itself is asked for less.
template <class Real>
SPH_HD inline bool clamp_to_end(Real& dt, int& limiter, double time, double t_end) {
    if (!(t_end > time)) return false;
    const double left = t_end - time;
    if (double(dt) < left) {
        if (double(dt) * 2.0 > left) {
            dt = Real(0.5 * left);
            limiter = kLimitOutput;
        }
        return false;
    }
    dt = Real(left);
    limiter = kLimitOutput;
    return true;
}

// What of a particle's new state is non-finite, checked in the order density or pressure (the
// pressure is non-finite where the density is, and with DFSPH also where its solve's kappa is),
// velocity, position: the index into kNonFiniteQuantities, or -1 if all is finite.
constexpr const char* kNonFiniteQuantities[3] = {"density or pressure", "velocity", "position"};

template <class Real>
SPH_HD inline bool all_finite(Real a, Real b, Real c) {
    return sph_isfinite(a) && sph_isfinite(b) && sph_isfinite(c);
}

template <class Real>
SPH_HD inline int nonfinite_quantity(Real pressure, Vec3<Real> v, Vec3<Real> x) {
    if (!sph_isfinite(pressure)) return 0;
    if (!all_finite(v.x, v.y, v.z)) return 1;
    if (!all_finite(x.x, x.y, x.z)) return 2;
    return -1;
}

}  // namespace sphcore
