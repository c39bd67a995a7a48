// Foam: diffuse spray, foam and air-bubble particles (Ihmsen, Akinci, Akinci & Teschner 2012,
// "Unified spray, foam and air bubbles for particle-based fluids", The Visual Computer 28(6)).
// A pass of its own after the fluid's step, not a term of the fluid's loops: the diffuse particles
// do not act on the fluid. The backends run it only when the scene has foam (effects.hpp: kFoam),
// on the step's start state (the sorted fluid and its grid), in this order:
//   1. each fluid particle's outward unit normal, then its potentials (accumulate_foam_pair over
//      its neighbours, foam_potentials) and how many diffuse particles it emits (emission_count);
//   2. each diffuse particle classified by its fluid neighbours and moved (advect_diffuse);
//      those whose lifetime is over are dropped, the rest kept in order;
//   3. the new ones appended in parent id order, k-th of parent i from emit_diffuse (up to the
//      scene's capacity; the rest are counted as dropped).
// Random numbers come from a hash of (step, parent id, k, draw), and every sum runs in grid.hpp's
// order (the partials by row): the two backends emit and move the same
// particles, bit for bit.
#pragma once

#include <cstdint>

#include "effects.hpp"
#include "grid.hpp"
#include "stages.hpp"

namespace sphcore {

// The diffuse particles' classes, by the number of fluid particles within h (Ihmsen, sec. 5).
enum DiffuseKind : int { kSpray = 0, kFoamKind = 1, kBubble = 2 };

template <class Real>
struct FoamParams {
    Real trapped_air_min, trapped_air_max;  // tau of the trapped-air potential [m/s]
    Real wave_crest_min, wave_crest_max;    // tau of the wave-crest potential [1]
    Real energy_min, energy_max;            // tau of the kinetic energy [J]
    Real trapped_air_rate, wave_crest_rate; // k_ta, k_wc: diffuse particles per second at full potential
    Real lifetime_min, lifetime_max;        // [s], uniform between them
    Real buoyancy, drag;                    // k_b, k_d of the bubbles
    Real emit_radius;                       // r_V: the emission cylinder's radius [m]
    Real surface_normal_min;                // |n| (effects.hpp's normal) of a surface particle
    Real inv_h;
    int spray_below, bubble_above;          // fewer neighbours: spray; more: bubble; else foam
    unsigned capacity;                      // diffuse particles at most
};

template <class Real>
FoamParams<Real> make_foam_params(const SceneConfig& s) {
    const FoamConfig& f = s.foam;
    FoamParams<Real> p{};
    p.trapped_air_min = Real(f.trapped_air[0]);
    p.trapped_air_max = Real(f.trapped_air[1]);
    p.wave_crest_min = Real(f.wave_crest[0]);
    p.wave_crest_max = Real(f.wave_crest[1]);
    p.energy_min = Real(0.5 * s.particle_mass * f.speed[0] * f.speed[0]);
    p.energy_max = Real(0.5 * s.particle_mass * f.speed[1] * f.speed[1]);
    p.trapped_air_rate = Real(f.trapped_air_rate);
    p.wave_crest_rate = Real(f.wave_crest_rate);
    p.lifetime_min = Real(f.lifetime[0]);
    p.lifetime_max = Real(f.lifetime[1]);
    p.buoyancy = Real(f.buoyancy);
    p.drag = Real(f.drag);
    p.emit_radius = Real(0.5 * std::cbrt(s.particle_mass / s.rest_density));  // half the rest spacing
    p.surface_normal_min = Real(f.surface_normal_min);
    p.inv_h = Real(1.0 / s.smoothing_radius);
    p.spray_below = f.spray_below;
    p.bubble_above = f.bubble_above;
    p.capacity = f.capacity;
    return p;
}

// Ihmsen's weight W~(r, h) = 1 - r / h within h (eq. 1), 0 beyond.
template <class Real>
SPH_HD inline Real foam_weight(Real r2, Real r, const SimParams<Real>& p, const FoamParams<Real>& f) {
    return r2 < p.kernel.h2 ? Real(1) - r * f.inv_h : Real(0);
}

// Phi(I, tau_min, tau_max) = (min(I, tau_max) - min(I, tau_min)) / (tau_max - tau_min)  (eq. 2).
template <class Real>
SPH_HD inline Real clamp_potential(Real value, Real lo, Real hi) {
    const Real a = value < hi ? value : hi, b = value < lo ? value : lo;
    return (a - b) / (hi - lo);
}

// 32-bit integer hash (Wellons' lowbias32) and a uniform number in [0, 1) from it (24 bits: exact
// in float and double alike).
SPH_HD inline std::uint32_t hash32(std::uint32_t x) {
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}
template <class Real>
SPH_HD inline Real uniform01(std::uint64_t step, std::uint32_t parent, std::uint32_t k, std::uint32_t draw) {
    std::uint32_t h = hash32(std::uint32_t(step) ^ hash32(std::uint32_t(step >> 32) + 0x9e3779b9U));
    h = hash32(h ^ parent);
    h = hash32(h ^ (k * 16u + draw));
    return Real(h >> 8) * Real(1.0 / 16777216.0);
}

// A fluid particle's raw potentials and neighbour count (Ihmsen, sec. 4):
//   trapped air  v_diff_i = sum_j |v_ij| (1 - v^_ij . x^_ij) W~(x_ij)            (eq. 3)
//   wave crest   kappa_i = sum_j (1 - n^_i . n^_j) W~(x_ij)  over j behind i's surface,
//                x^_ji . n^_i < 0, counted only where v^_i . n^_i >= 0.6       (eqs. 4-5)
//   kinetic      E_k = m |v_i|^2 / 2                                            (eq. 6)
// with x_ij = x_i - x_j, v_ij = v_i - v_j and n^ the outward unit normal: the opposite of
// effects.hpp's n (which points into the fluid). Only surface particles, |n| >= surface_normal_min,
// have a normal: elsewhere the direction of n is noise. neighbours: fluid particles within h, i included.
template <class Real>
struct FoamPotentials {
    Real trapped_air, wave_crest, kinetic_energy;
    int neighbours;
};

// The outward unit normal of effects.hpp's n, or 0 below the surface threshold (once per particle).
template <class Real>
SPH_HD inline Vec3<Real> outward_unit_normal(Vec3<Real> n, const FoamParams<Real>& f) {
    const Real len = sph_sqrt(dot(n, n));
    if (!(len >= f.surface_normal_min) || !(len > Real(0))) return {0, 0, 0};
    const Real s = Real(-1) / len;
    return {s * n.x, s * n.y, s * n.z};
}

// The pair (i, j)'s terms of the sums above, added to trapped, crest and count (the neighbour count,
// as a Real): (dx, dy, dz) = x_i - x_j, (wx, wy, wz) = v_i - v_j, n_i and n_j the outward unit
// normals (0 off the surface). j = i, or a coincident j, adds 1 to the count and nothing else.
// Selects, no branches: the CPU's SIMD loops vectorise it.
template <class Real>
SPH_HD inline void accumulate_foam_pair(Real& trapped, Real& crest, Real& count, Real dx, Real dy, Real dz, Real wx,
                                        Real wy, Real wz, Vec3<Real> ni, Vec3<Real> nj, const SimParams<Real>& p,
                                        const FoamParams<Real>& f) {
    const Real r2 = norm2(dx, dy, dz);
    const bool within = r2 < p.kernel.h2;
    const bool apart = within & (r2 >= p.kernel.min_r2);
    const Real r = sph_sqrt(r2);
    const Real w = apart ? Real(1) - r * f.inv_h : Real(0);
    const Real inv_r = apart ? Real(1) / r : Real(0);
    // |v_ij| (1 - v^_ij . x^_ij) = |v_ij| - v_ij . x_ij / r
    trapped = sph_fma(sph_sqrt(norm2(wx, wy, wz)) - dot3(wx, wy, wz, dx, dy, dz) * inv_r, w, trapped);
    const bool behind = dot3(dx, dy, dz, ni.x, ni.y, ni.z) > Real(0);  // x_ji . n_i < 0
    const Real bend = Real(1) - dot(ni, nj);
    crest = sph_fma((behind & (dot(nj, nj) > Real(0))) ? bend : Real(0), w, crest);
    count = count + (within ? Real(1) : Real(0));
}

// The potentials from the pair sums, with the particle's velocity and outward unit normal.
template <class Real>
SPH_HD inline FoamPotentials<Real> foam_potentials(Real trapped, Real crest, Real count, Vec3<Real> vi, Vec3<Real> ni,
                                                   const SimParams<Real>& p) {
    const Real speed2 = dot(vi, vi);
    // delta^vn: a surface particle moving outwards, v^_i . n^_i >= 0.6
    const bool cresting = dot(ni, ni) > Real(0) && speed2 > Real(0) && dot(vi, ni) >= Real(0.6) * sph_sqrt(speed2);
    return {trapped, cresting ? crest : Real(0), Real(0.5) * p.mass * speed2, int(count)};
}

// How many diffuse particles fluid particle `id` emits this step: n_d = I_k (k_ta I_ta + k_wc I_wc) dt
// (eq. 7, with the clamped potentials I), rounded down or up at random with the fraction's odds,
// so that the expected number is n_d.
template <class Real>
SPH_HD inline unsigned emission_count(const FoamPotentials<Real>& u, Real dt, std::uint64_t step, std::uint32_t id,
                                      const FoamParams<Real>& f) {
    const Real i_k = clamp_potential(u.kinetic_energy, f.energy_min, f.energy_max);
    if (!(i_k > Real(0)) || !(dt > Real(0))) return 0;
    const Real i_ta = clamp_potential(u.trapped_air, f.trapped_air_min, f.trapped_air_max);
    const Real i_wc = clamp_potential(u.wave_crest, f.wave_crest_min, f.wave_crest_max);
    const Real n_d = i_k * sph_fma(f.trapped_air_rate, i_ta, f.wave_crest_rate * i_wc) * dt;
    return unsigned(n_d + uniform01<Real>(step, id, 0xffffu, 0));
}

SPH_HD inline int classify_diffuse(int neighbours, int spray_below, int bubble_above) {
    return neighbours < spray_below ? kSpray : (neighbours > bubble_above ? kBubble : kFoamKind);
}

// A diffuse particle: position and remaining lifetime, velocity and class (DiffuseKind, as Real).
template <class Real>
struct DiffuseParticle {
    Vec3<Real> x;
    Real lifetime;
    Vec3<Real> v;
    Real kind;
};

// The k-th diffuse particle of fluid particle `id` (at x, velocity v, `neighbours` fluid neighbours),
// emitted this step (Ihmsen, sec. 4.3): placed in the cylinder of radius r_V around the particle's
// path over the step, x + r (cos t e1 + sin t e2) + s v dt with e1, e2 normal to v, r^2 and t
// uniform (here: a uniform point of the disc by rejection, which needs no trigonometry, so that
// the backends round alike) and s uniform in [0, 1); moving with the particle's velocity (Ihmsen
// add the radial offset, in metres, to it: beside v it is negligible, and left out); a lifetime
// uniform in [lifetime_min, lifetime_max]; classified by its parent's neighbours.
template <class Real>
SPH_HD inline DiffuseParticle<Real> emit_diffuse(Vec3<Real> x, Vec3<Real> v, int neighbours, Real dt,
                                                 std::uint64_t step, std::uint32_t id, std::uint32_t k,
                                                 const FoamParams<Real>& f) {
    const Real speed = sph_sqrt(dot(v, v));  // > 0: a particle at rest has I_k = 0 and emits nothing
    const Vec3<Real> t{v.x / speed, v.y / speed, v.z / speed};
    // e1 = normalise(a x t) with a the axis least aligned with t, e2 = t x e1
    const bool along_x = t.x * t.x > Real(0.81);
    const Vec3<Real> c = along_x ? Vec3<Real>{Real(0), t.z, -t.y} : Vec3<Real>{-t.z, Real(0), t.x};
    const Real inv_c = Real(1) / sph_sqrt(dot(c, c));
    const Vec3<Real> e1{c.x * inv_c, c.y * inv_c, c.z * inv_c};
    const Vec3<Real> e2{t.y * e1.z - t.z * e1.y, t.z * e1.x - t.x * e1.z, t.x * e1.y - t.y * e1.x};
    Real a = Real(0), b = Real(0);
    for (std::uint32_t draw = 0; draw < 16; draw += 2) {  // misses all 8: the axis (odds 1e-5)
        const Real u = Real(2) * uniform01<Real>(step, id, k, draw) - Real(1);
        const Real w = Real(2) * uniform01<Real>(step, id, k, draw + 1) - Real(1);
        if (norm2(u, w, Real(0)) <= Real(1)) { a = u; b = w; break; }
    }
    const Real along = uniform01<Real>(step, id, k, 14) * speed * dt;
    const Real ra = f.emit_radius * a, rb = f.emit_radius * b;
    DiffuseParticle<Real> d;
    d.x = {x.x + ra * e1.x + rb * e2.x + along * t.x, x.y + ra * e1.y + rb * e2.y + along * t.y,
           x.z + ra * e1.z + rb * e2.z + along * t.z};
    d.v = v;
    d.lifetime = sph_fma(uniform01<Real>(step, id, k, 15), f.lifetime_max - f.lifetime_min, f.lifetime_min);
    d.kind = Real(classify_diffuse(neighbours, f.spray_below, f.bubble_above));
    return d;
}

// One step of a diffuse particle (Ihmsen, sec. 5), by its class from its fluid neighbours within h:
//   spray   ballistic: v += g dt, x += v dt
//   foam    carried by the fluid: v = v~, x += v~ dt
//   bubble  buoyant and dragged: v += -k_b g dt + k_d (v~ - v), x += v dt
// with v~ = sum_f v_f W~ / sum_f W~ the fluid's velocity there; then the obstacles and the walls as
// for fluid particles. Every class ages by dt (Ihmsen age the foam alone: a spray particle on a dry
// floor or a bubble under a lid would then live for ever); returns whether it lives on.
// Fluid: the sorted fluid at the step's start, with position(j) and velocity(j).
template <class Real, class Fluid>
SPH_HD inline bool advect_diffuse(DiffuseParticle<Real>& d, Real dt, const Fluid& fluid, const CellStarts& cells,
                                  const SimParams<Real>& p, const FoamParams<Real>& f) {
    if (!(dt > Real(0))) return true;  // a step past advance()'s end changes nothing
    Real sx[kSumLanes] = {}, sy[kSumLanes] = {}, sz[kSumLanes] = {}, sw[kSumLanes] = {};
    int neighbours = 0;
    for_each_pruned_row(d.x.x, d.x.y, d.x.z, p, cells, [&](unsigned b, unsigned e, int position) {
        const unsigned q = row_partial(position);
        for (unsigned j = b; j < e; ++j) {
            const Vec3<Real> xj = fluid.position(j);
            const Real r2 = norm2(d.x.x - xj.x, d.x.y - xj.y, d.x.z - xj.z);
            if (!(r2 < p.kernel.h2)) continue;
            ++neighbours;
            const Real w = foam_weight(r2, sph_sqrt(r2), p, f);
            const Vec3<Real> vj = fluid.velocity(j);
            sx[q] = sph_fma(w, vj.x, sx[q]);
            sy[q] = sph_fma(w, vj.y, sy[q]);
            sz[q] = sph_fma(w, vj.z, sz[q]);
            sw[q] = sw[q] + w;
        }
    });
    for_each_fold([&](unsigned o) {
        for (unsigned q = 0; q < o; ++q) {
            sx[q] = sx[q] + sx[q + o];
            sy[q] = sy[q] + sy[q + o];
            sz[q] = sz[q] + sz[q + o];
            sw[q] = sw[q] + sw[q + o];
        }
    });
    const int kind = classify_diffuse(neighbours, f.spray_below, f.bubble_above);
    d.kind = Real(kind);
    Vec3<Real>& v = d.v;
    if (kind == kSpray) {
        v = {sph_fma(dt, p.gravity.x, v.x), sph_fma(dt, p.gravity.y, v.y), sph_fma(dt, p.gravity.z, v.z)};
    } else {
        // foam and bubbles have neighbours: sw > 0 (each within h weighs 1 - r/h > 0)
        const Vec3<Real> fluid_v{sx[0] / sw[0], sy[0] / sw[0], sz[0] / sw[0]};
        if (kind == kFoamKind) {
            v = fluid_v;
        } else {
            const Real lift = -f.buoyancy * dt;
            v = {v.x + sph_fma(lift, p.gravity.x, f.drag * (fluid_v.x - v.x)),
                 v.y + sph_fma(lift, p.gravity.y, f.drag * (fluid_v.y - v.y)),
                 v.z + sph_fma(lift, p.gravity.z, f.drag * (fluid_v.z - v.z))};
        }
    }
    const Vec3<Real> x_start = d.x;
    d.x = {sph_fma(dt, v.x, d.x.x), sph_fma(dt, v.y, d.x.y), sph_fma(dt, v.z, d.x.z)};
    walls(d.x, v, p);
    keep_out_of_obstacles<true>(x_start, d.x, v, p);  // (a pass of its own: every obstacle's test)
    d.lifetime = d.lifetime - dt;
    return d.lifetime > Real(0) && all_finite(d.x.x, d.x.y, d.x.z) && all_finite(v.x, v.y, v.z);
}

}  // namespace sphcore
