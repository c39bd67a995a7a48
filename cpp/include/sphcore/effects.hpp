// The effects a scene can call for, beyond the seed's pressure and gravity, as a bit mask. Each
// pass of a backend is a template on the bits it reads (with_effects below picks the scene's at the
// pass's launch, once a pass, not once a particle), so an effect that is off is not in the inner
// loop at all, and a pass is compiled once for each subset of its own bits only: the force pass for
// every mask of kAllEffects, the density pass twice (obstacles or not). Adding an effect: a bit
// here, its row in kEffectNames, its term below, its entry in python/sphcore/scene_fields.py (the
// parameter that sets it), tests and a row of bench/effects.py.
// (Gravity is an effect of the scene as well, but a per-particle constant: off, it is zero.)
#pragma once

#include <type_traits>
#include <utility>

#include "params.hpp"

namespace sphcore {

enum Effect : unsigned {
    kViscosity = 1u << 0,             // the seed's viscosity force (Mueller 2003, eq. 14)
    kArtificialViscosity = 1u << 1,   // Monaghan 1992
    kXsph = 1u << 2,                  // Monaghan 1989
    kSurfaceTension = 1u << 3,        // Akinci et al. 2013: cohesion and curvature (a normal pass)
    kObstacles = 1u << 4,             // Akinci et al. 2012 boundary particles, and no entry
    // Not an effect: the pressure force's form (scene pressure_force = "monaghan"; pressure_factor
    // below). A bit of the same mask so that the average form pays nothing for the other: a run-time
    // choice costs the force kernels registers, and so occupancy (bench/NOTES.md, "Effects: what the
    // masks cost the force kernel").
    kMonaghanPressure = 1u << 5,
    kFoam = 1u << 6,                  // Ihmsen et al. 2012 diffuse particles (foam.hpp)
    // Not an effect a scene lists: set (with kObstacles) when an obstacle is a triangle mesh or
    // moves (moving_obstacles.hpp: the crossing test, the bodies' frames and their pair terms), so
    // that boxes and spheres at rest run only their own short tests
    kMeshesOrMotion = 1u << 7,
};
// The effects that are terms of the fluid's loops. Foam is a pass of its own after the fluid's
// (foam.hpp), which the solvers create only for a scene with foam: it doubles no kernel.
constexpr unsigned kAllEffects =
    kViscosity | kArtificialViscosity | kXsph | kSurfaceTension | kObstacles | kMonaghanPressure | kMeshesOrMotion;
constexpr unsigned kPassEffects = kFoam;

// The effects a scene can list, by the names scenes use, in the order a scene's effects are kept:
// the one list of effect names (the bindings expose it as _core.EFFECTS; each effect's parameter is
// its entry in python/sphcore/scene_fields.py). Bit 0: an effect with no compiled term (gravity).
struct EffectName {
    const char* name;
    unsigned bit;
};
constexpr EffectName kEffectNames[] = {
    {"gravity", 0u},
    {"viscosity", kViscosity},
    {"artificial_viscosity", kArtificialViscosity},
    {"xsph", kXsph},
    {"surface_tension", kSurfaceTension},
    {"obstacles", kObstacles},
    {"foam", kFoam},
};

SPH_HD constexpr bool has(unsigned effects, Effect e) { return (effects & e) != 0; }
// The effects that read the surface normals (a pass of their own before the forces): surface
// tension's curvature, foam's potentials (its surface particles and their crests: foam.hpp).
SPH_HD constexpr bool needs_normals(unsigned effects) { return has(effects, kSurfaceTension) || has(effects, kFoam); }

// Calls fn(std::integral_constant<unsigned, effects & Reads>{}): the run-time mask as a compile-time
// one, restricted to the bits a pass reads, so that the pass is instantiated once for each subset of
// Reads. Mask walks those subsets in increasing order ((Mask - Reads) & Reads is the next one).
// Masks that no scene has (meshes or motion without obstacles) are not instantiated.
SPH_HD constexpr bool possible_mask(unsigned mask) { return !((mask & kMeshesOrMotion) && !(mask & kObstacles)); }

template <unsigned Reads, unsigned Mask = 0, class Fn>
decltype(auto) with_effects(unsigned effects, Fn&& fn) {
    if constexpr (!possible_mask(Mask)) {  // never Reads itself, which has kObstacles where it has kMeshesOrMotion
        return with_effects<Reads, ((Mask - Reads) & Reads)>(effects, std::forward<Fn>(fn));
    } else {
        if constexpr (Mask != Reads)
            if ((effects & Reads) != Mask) return with_effects<Reads, ((Mask - Reads) & Reads)>(effects, std::forward<Fn>(fn));
        return fn(std::integral_constant<unsigned, Mask>{});
    }
}

// The pressure force density on i from j is -m pressure_factor grad W_spiky, by the scene's pressure_force:
//   average (Mueller 2003, eq. 10): (p_i + p_j) / (2 rho_j). Inside the fluid this is half the pressure
//     gradient (bench/NOTES.md): the fluid moves as with gas constant k / 2;
//   monaghan (Monaghan 1992): rho_i (p_i / rho_i^2 + p_j / rho_j^2), the full gradient.
// Both are symmetric in i and j (momentum is conserved). (Here, not in stages.hpp: the boundaries
// below push in the same form.)
template <unsigned Effects, class Real>
SPH_HD inline Real pressure_factor(Real p_i, Real p_j, Real inv_rho_i, Real inv_rho_j) {
    if constexpr (has(Effects, kMonaghanPressure))
        return (p_i * inv_rho_i * inv_rho_i + p_j * inv_rho_j * inv_rho_j) * (Real(1) / inv_rho_i);
    else
        return Real(0.5) * (p_i + p_j) * inv_rho_j;
}

// Artificial viscosity (Monaghan 1992, Annu. Rev. Astron. Astrophys. 30, eq. 4.1 with beta = 0), as the
// pressure-like term rho_i Pi_ij of an approaching pair, 0 for a receding one:
//   Pi_ij = -alpha c mu_ij / rho_ij,  mu_ij = h v_ij . x_ij / (r^2 + 0.01 h^2),  rho_ij = (rho_i + rho_j) / 2
// It damps the compressions that the seed's pressure force (not derived from an energy) would
// otherwise pump energy into: particle noise without physical viscosity, stiff equations of
// state, pairs falling through each other. approach = (v_j - v_i) . (x_i - x_j) = -v_ij . x_ij.
template <class Real>
SPH_HD inline Real artificial_viscosity(Real approach, Real r2, Real inv_rho_i, Real inv_rho_j,
                                        const SimParams<Real>& p) {
    if (!(approach > Real(0))) return Real(0);
    // rho_i / rho_ij = 2 inv_rho_j / (inv_rho_i + inv_rho_j)
    return p.av_alpha_c_h * approach * Real(2) * inv_rho_j / ((r2 + p.av_eps_h2) * (inv_rho_i + inv_rho_j));
}

// XSPH (Monaghan 1989, J. Comput. Phys. 82, eq. 2.6): particles move with their velocity plus
// epsilon times its neighbours' smoothed difference,
//   dx_i/dt = v_i + epsilon sum_j m (v_j - v_i) W_poly6(r_ij, h) / rho_ij,  rho_ij = (rho_i + rho_j) / 2,
// which keeps particles ordered without changing momentum. As the factor of (v_j - v_i); the
// velocities are those the force pass reads (the start of the step).
template <class Real>
SPH_HD inline Real xsph_factor(Real r2, Real inv_rho_i, Real inv_rho_j, const SimParams<Real>& p) {
    // m / rho_ij = 2 m inv_rho_i inv_rho_j / (inv_rho_i + inv_rho_j)
    return p.xsph_epsilon_m * w_poly6(r2, p.kernel) * Real(2) * inv_rho_i * inv_rho_j / (inv_rho_i + inv_rho_j);
}

// Surface tension (Akinci, Akinci & Teschner 2013, ACM TOG 32(6), eqs. 1-6). A pass after the
// densities gives each particle its surface normal, scaled so that it vanishes inside the fluid,
//   n_i = h sum_j m / rho_j grad W_spiky(x_i - x_j, h)        (points into the fluid)
// and the force pass adds, per neighbour, cohesion (kernels.hpp: C) and a curvature term,
//   a_i += -gamma sum_{j!=i} K_ij (m C(r) (x_i - x_j) / r + (n_i - n_j)),  K_ij = 2 rho0 / (rho_i + rho_j)
// (K_ij > 1 where the fluid is thin: it strengthens the pull of the surface's sparse particles).
// The pairs are antisymmetric, so momentum is kept. Akinci pair it with a pressure that does not pull
// (clamp_negative_pressure), so the surface's cohesion is this term's alone.
template <class Real>
SPH_HD inline void accumulate_normal(Real& nx, Real& ny, Real& nz, Real dx, Real dy, Real dz, Real inv_rho_j,
                                     const SimParams<Real>& p) {
    const Real r2 = norm2(dx, dy, dz);
    const Real s = p.normal_scale * inv_rho_j * grad_spiky_over_r(r2, sph_sqrt(r2), p.kernel);
    nx = sph_fma(s, dx, nx);
    ny = sph_fma(s, dy, ny);
    nz = sph_fma(s, dz, nz);
}

// The force density rho_i a_i of the pair (i, j), as the factor k of the vector (tx, ty, tz) (the
// force pass adds k t): (dx, dy, dz) = x_i - x_j, (dnx, dny, dnz) = n_i - n_j.
template <class Real>
SPH_HD inline void surface_tension_term(Real& k, Real& tx, Real& ty, Real& tz, Real dx, Real dy, Real dz, Real dnx,
                                        Real dny, Real dnz, Real r2, Real r, Real inv_rho_i, Real inv_rho_j,
                                        const SimParams<Real>& p) {
    // rho_i K_ij = 2 rho0 inv_rho_j / (inv_rho_i + inv_rho_j); the curvature term only within h
    k = r2 < p.kernel.h2 ? p.minus_2_gamma_rho0 * inv_rho_j / (inv_rho_i + inv_rho_j) : Real(0);
    const Real cohesion = p.mass * cohesion_over_r(r2, r, p.kernel);
    tx = sph_fma(cohesion, dx, dnx);
    ty = sph_fma(cohesion, dy, dny);
    tz = sph_fma(cohesion, dz, dnz);
}

// Obstacles (Akinci, Ihmsen, Akinci, Solenthaler & Teschner 2012, "Versatile rigid-fluid coupling
// for incompressible SPH", ACM TOG 31(4), eqs. 4-10). Each obstacle's surface is sampled by static
// boundary particles b (python/sphcore/obstacles.py), each standing for the fluid mass
//   Psi_b = rho0 / sum_k W_poly6(x_b - x_k, h)      (k: boundary particles, b included)
// so that sparse and dense samplings weigh alike. They add to a fluid particle's density
//   rho_i += sum_b Psi_b W_poly6(x_i - x_b, h)
// and push it with its own pressure (mirrored, not pulling: max(p_i, 0)), the force density
//   f_i += - sum_b Psi_b max(p_i, 0) / rho_i grad W_spiky(x_i - x_b, h)
// (with pressure_force = monaghan, twice that: the mirrored pair's p_i / rho_i^2 + p_b / rho_b^2)
// and, with viscosity, hold it (no slip: the boundary is at rest)
//   f_i += mu sum_b Psi_b / rho0 (0 - v_i) lap W_viscosity(x_i - x_b, h).
// The backends keep Psi_b / m per boundary particle (boundary.hpp): the density's sum is in units of
// m and of poly6's constant (density_term).
template <class Real>
SPH_HD inline void accumulate_boundary_density(Real& w_sum, Real r2, Real psi_over_m, const SimParams<Real>& p) {
    w_sum = sph_fma(psi_over_m, poly6_shape_of_gap(support_gap(r2, p.kernel)), w_sum);
}

// (dx, dy, dz) = x_i - x_b; (vx, vy, vz) = v_i; pressure_i = max(p_i, 0).
template <unsigned Effects, class Real>
SPH_HD inline void accumulate_boundary_force(Real& fx, Real& fy, Real& fz, Real dx, Real dy, Real dz, Real vx, Real vy,
                                             Real vz, Real psi_over_m, Real pressure_i, Real inv_rho_i,
                                             const SimParams<Real>& p) {
    const Real r2 = norm2(dx, dy, dz);
    const Real r = sph_sqrt(r2);
    const Real psi = psi_over_m * p.mass;
    // the boundary particle as a mirrored neighbour (p_b = p_i, rho_b = rho_i) in the pressure
    // force's form: the seed's gives Akinci's p_i / rho_i
    const Real push = -psi * pressure_factor<Effects>(pressure_i, pressure_i, inv_rho_i, inv_rho_i) * grad_spiky_over_r(r2, r, p.kernel);
    fx = sph_fma(push, dx, fx);
    fy = sph_fma(push, dy, fy);
    fz = sph_fma(push, dz, fz);
    if constexpr (has(Effects, kViscosity)) {
        const Real hold = -p.boundary_viscosity * psi * lap_viscosity(r2, r, p.kernel);
        fx = sph_fma(hold, vx, fx);
        fy = sph_fma(hold, vy, fy);
        fz = sph_fma(hold, vz, fz);
    }
}

// No fluid particle enters an obstacle, whatever the boundary particles' pressure managed.
// A box or a sphere: one inside is put on the nearest point of the surface (a box's nearest face; a sphere's radius, a
// relative 1e-6 beyond it, so that rounding leaves it outside), and the velocity's component into
// the surface is multiplied by wall_damping, as at the box walls. A box's faces on the walls of the
// scene's box (an obstacle standing on the floor) are not exits.
template <class Real>
SPH_HD inline void keep_out_of(const ObstacleGeometry<Real>& o, Vec3<Real>& x, Vec3<Real>& v, const SimParams<Real>& p) {
    const Real damping = p.wall_damping;
    if (o.kind == kObstacleBox) {
        if (!(x.x > o.a.x && x.x < o.b.x && x.y > o.a.y && x.y < o.b.y && x.z > o.a.z && x.z < o.b.z)) return;
        Real* xs[3] = {&x.x, &x.y, &x.z};
        Real* vs[3] = {&v.x, &v.y, &v.z};
        const Real lo[3] = {o.a.x, o.a.y, o.a.z}, hi[3] = {o.b.x, o.b.y, o.b.z};
        const Real wall_lo[3] = {p.box_min.x, p.box_min.y, p.box_min.z}, wall_hi[3] = {p.box_max.x, p.box_max.y, p.box_max.z};
        int axis = -1;
        bool to_hi = false;
        Real depth = Real(0);
        for (int k = 0; k < 3; ++k) {
            const bool lo_open = !(p.walls && lo[k] <= wall_lo[k]), hi_open = !(p.walls && hi[k] >= wall_hi[k]);
            const Real below = *xs[k] - lo[k], above = hi[k] - *xs[k];
            if (lo_open && (axis < 0 || below < depth)) { depth = below; axis = k; to_hi = false; }
            if (hi_open && (axis < 0 || above < depth)) { depth = above; axis = k; to_hi = true; }
        }
        if (axis < 0) return;  // a box filling the scene's box across: validation refuses it
        *xs[axis] = to_hi ? hi[axis] : lo[axis];
        Real& vn = *vs[axis];
        if (to_hi ? vn < Real(0) : vn > Real(0)) vn *= damping;
        return;
    }
    const Real radius = o.b.x;
    const Real dx = x.x - o.a.x, dy = x.y - o.a.y, dz = x.z - o.a.z;
    const Real r2 = norm2(dx, dy, dz);
    if (!(r2 < radius * radius)) return;
    const Real r = sph_sqrt(r2);
    // the outward normal; at the very centre, up
    const Vec3<Real> n = r > Real(0) ? Vec3<Real>{dx / r, dy / r, dz / r} : Vec3<Real>{0, 1, 0};
    const Real out = radius * Real(1 + 1e-6);
    x = {sph_fma(out, n.x, o.a.x), sph_fma(out, n.y, o.a.y), sph_fma(out, n.z, o.a.z)};
    const Real vn = dot3(v.x, v.y, v.z, n.x, n.y, n.z);
    if (vn < Real(0)) {
        const Real change = (damping - Real(1)) * vn;
        v = {sph_fma(change, n.x, v.x), sph_fma(change, n.y, v.y), sph_fma(change, n.z, v.z)};
    }
}


// A mesh: the particle's path over the step, the segment x0 -> x1, must cross none of its
// triangles (two-sided: a plate thinner than the particle spacing, or an open sheet, stops it
// too, and no thickness is needed). mesh_crossing finds the segment's first crossing, at
// x0 + s (x1 - x0) with the smallest s in [0, 1], among the triangles binned where the segment's
// bounds are, and that triangle's unit normal on x0's side. The plane itself belongs to the front
// (the side the normal points to): a path from the back that ends on it crosses, one from the
// front does not, and a path from the plane crosses where it goes behind it.
// In double: the side of a plane is told to a rounding of the coordinates, not of Real's.
// Barycentric coordinates within kMeshEdgeTolerance of a triangle count as on it, so that a path
// through a shared edge or vertex meets at least one of its triangles.
constexpr double kMeshEdgeTolerance = 1e-7;

template <class Real>
SPH_HD inline bool mesh_crossing(const ObstacleGeometry<Real>& o, const ObstacleView<Real>& set, const double (&x0)[3],
                                 const double (&x1)[3], double& s_first, double (&normal)[3]) {
    int lo[3], hi[3];
    for (int k = 0; k < 3; ++k) {
        const double a = ((x0[k] < x1[k] ? x0[k] : x1[k]) - o.bin_origin[k]) * o.inv_bin;
        const double b = ((x0[k] < x1[k] ? x1[k] : x0[k]) - o.bin_origin[k]) * o.inv_bin;
        if (!(b >= 0.0) || !(a < double(o.bins[k]))) return false;  // (NaN: no crossing either)
        lo[k] = a > 0.0 ? int(a) : 0;
        hi[k] = b < double(o.bins[k]) ? int(b) : o.bins[k] - 1;
    }
    bool crossed = false;
    for (int z = lo[2]; z <= hi[2]; ++z)
        for (int y = lo[1]; y <= hi[1]; ++y)
            for (int x = lo[0]; x <= hi[0]; ++x) {
                const unsigned bin = o.first_bin + unsigned((z * o.bins[1] + y) * o.bins[0] + x);
                for (unsigned k = set.bin_start[bin]; k < set.bin_start[bin + 1]; ++k) {
                    const MeshTriangle& t = set.triangles[set.bin_triangles[k]];
                    const double w0[3] = {x0[0] - t.a[0], x0[1] - t.a[1], x0[2] - t.a[2]};
                    const double w1[3] = {x1[0] - t.a[0], x1[1] - t.a[1], x1[2] - t.a[2]};
                    const double d0 = w0[0] * t.n[0] + w0[1] * t.n[1] + w0[2] * t.n[2];
                    const double d1 = w1[0] * t.n[0] + w1[1] * t.n[1] + w1[2] * t.n[2];
                    const bool front = d0 >= 0.0;
                    if (front ? !(d1 < 0.0) : !(d1 >= 0.0)) continue;
                    const double s = d0 / (d0 - d1);
                    if (!(s < s_first)) continue;
                    const double q[3] = {w0[0] + s * (w1[0] - w0[0]), w0[1] + s * (w1[1] - w0[1]), w0[2] + s * (w1[2] - w0[2])};
                    const double q1 = q[0] * t.e1[0] + q[1] * t.e1[1] + q[2] * t.e1[2];
                    const double q2 = q[0] * t.e2[0] + q[1] * t.e2[1] + q[2] * t.e2[2];
                    const double u = (t.d22 * q1 - t.d12 * q2) * t.inv_det, v = (t.d11 * q2 - t.d12 * q1) * t.inv_det;
                    if (u < -kMeshEdgeTolerance || v < -kMeshEdgeTolerance || u + v > 1.0 + kMeshEdgeTolerance) continue;
                    s_first = s;
                    const double side = front ? 1.0 : -1.0;
                    normal[0] = side * t.n[0];
                    normal[1] = side * t.n[1];
                    normal[2] = side * t.n[2];
                    crossed = true;
                }
            }
    return crossed;
}

// A path x0 -> x1 that crosses the mesh stops where it meets the surface, mesh_margin off it on
// the side it came from (into `stopped`, with that side's normal n); if that shortened path crosses
// another triangle (a concave corner), it stays at x0. False (nothing written) if it crosses none.
template <class Real>
SPH_HD inline bool mesh_stop(const ObstacleGeometry<Real>& o, const ObstacleView<Real>& set, const double (&x0)[3],
                             const double (&x1)[3], double (&stopped)[3], double (&n)[3]) {
    double s = 2.0;
    if (!mesh_crossing(o, set, x0, x1, s, n)) return false;
    const double m = set.mesh_margin;
    for (int k = 0; k < 3; ++k) stopped[k] = x0[k] + s * (x1[k] - x0[k]) + m * n[k];
    double s_again = 2.0, n_again[3];
    if (mesh_crossing(o, set, x0, stopped, s_again, n_again))
        for (int k = 0; k < 3; ++k) stopped[k] = x0[k];
    return true;
}

// The velocity's component into a surface of unit normal n multiplied by wall_damping, as at the
// box walls.
template <class Real>
SPH_HD inline void damp_into(Vec3<Real>& v, const double (&n)[3], const SimParams<Real>& p) {
    const Vec3<Real> nr{Real(n[0]), Real(n[1]), Real(n[2])};
    const Real vn = dot3(v.x, v.y, v.z, nr.x, nr.y, nr.z);
    if (vn < Real(0)) {
        const Real change = (p.wall_damping - Real(1)) * vn;
        v = {sph_fma(change, nr.x, v.x), sph_fma(change, nr.y, v.y), sph_fma(change, nr.z, v.z)};
    }
}

// A static mesh: the particle's step from x_start to x (mesh_stop), its velocity damped into the surface.
template <class Real>
SPH_HD inline void keep_out_of_mesh(const ObstacleGeometry<Real>& o, Vec3<Real> x_start, Vec3<Real>& x, Vec3<Real>& v,
                                    const SimParams<Real>& p) {
    const double x0[3] = {double(x_start.x), double(x_start.y), double(x_start.z)};
    const double x1[3] = {double(x.x), double(x.y), double(x.z)};
    double stopped[3], n[3];
    if (!mesh_stop(o, p.obstacles, x0, x1, stopped, n)) return;
    x = {Real(stopped[0]), Real(stopped[1]), Real(stopped[2])};
    damp_into(v, n, p);
}

}  // namespace sphcore
