// The fluid stage's kernels and their launches (fluid.cuh: the stage and its place in the step), a
// template on the precision: fluid_float.cu and fluid_double.cu each include this file and
// instantiate the launches for their precision, so that the build compiles the two halves of the
// backend's largest set of kernels (the force pass's, one for each effects mask, layout and
// precision) in parallel. ptxas's code for a kernel can depend on the kernels compiled before it
// in the same object (a translation unit of the force kernels alone allocated one of them
// differently): each half keeps all its precision's fluid kernels, in their order here, and a
// further split is one that bench/compare_sass.sh shows leaves the machine code as it was.
//   density and pressure (Mueller et al. 2003, eq. 3; the equation of state: stages.hpp) and the
//     end of that pass; surface normals (Akinci et al. 2013);
//   forces, integration and walls (stages.hpp's acceleration and integrate; effects.hpp's pair
//     terms: pressure, Mueller et al. 2003, eq. 10, or Monaghan 1992; viscosity; artificial
//     viscosity; XSPH; surface tension; boundary particles) and the end of that pass.
// In the density and force kernels each particle has kSumLanes threads, one per partial sum of
// grid.hpp's order, when the scene's threads fit on the device at once: each walks the neighbour
// rows of its partial (grid.hpp: the partials are by row) as one run, and they combine their
// partials with warp shuffles in that order. Larger scenes have one thread per particle, holding
// all its partials. Scenes whose warps fill at most 4/5 of the device run the density and force
// kernels a warp a particle, its lanes sharing the candidates. The density kernel tests every
// candidate against h and records the answers (neighbour_masks.hpp); the normals, forces and the
// pressure solver's kernels then run their pair terms on the neighbours alone.
#pragma once

#include <cstddef>

#include "fluid.cuh"
#include "pair_walk.cuh"
#include "sphcore/effects.hpp"
#include "sphcore/grid.hpp"
#include "sphcore/neighbour_masks.hpp"
#include "sphcore/stages.hpp"

namespace sphcore::gpu {
namespace {

// Writes rho, p and, into sv[i].w, 1 / rho (this kernel reads only sx, so that is race-free).
// In a step (not at load) its first thread also starts the step on the device clock: counts it
// and, adaptive, sets its dt from the last force pass's maxima (the shared step_limit), shortened
// to land on clock.t_end. A step with nothing left to advance (advance() launches whole graphs)
// integrates with step_dt = 0, is not counted and leaves the clock and its maxima as they were:
// it changes nothing. The force kernel reads the clock after it: launches on one stream run in
// order, so every force thread sees this step's values.
// An adaptive step's dt (and its limiter) and the clock's time after it: from the last force
// pass's maxima, shortened to land on c.t_end when advancing. False: the step is past t_end.
template <class Real>
__device__ bool next_adaptive_step(const DeviceClock<Real>& c, const SimParams<Real>& p, Real& dt, int& limiter,
                                   double& time_after) {
    if (c.t_end > 0.0 && !(c.time < c.t_end)) return false;
    limiter = kLimitMax;
    dt = step_limit(c.v2max, c.a2max, p.dt, p, limiter);
    const bool last = c.t_end > 0.0 && clamp_to_end(dt, limiter, c.time, c.t_end);
    time_after = last ? c.t_end : c.time + double(dt);
    return true;
}

template <class Real>
__device__ void start_step(DeviceClock<Real>* c, const SimParams<Real>& p, bool adaptive) {
    if (adaptive) {
        Real dt;
        int limiter;
        double time_after;
        if (!next_adaptive_step(*c, p, dt, limiter, time_after)) {  // past the end
            c->step_dt = Real(0);
            return;
        }
        c->dt = c->step_dt = dt;
        c->limiter = limiter;
        c->time = time_after;
        ++c->steps;
        c->v2max = c->a2max = Real(0);
    } else {
        ++c->steps;
    }
}

// The moving obstacles' pose pass (moving_obstacles.hpp), a thread a body, before the step's sort:
// the clock's time now and after the step, as start_step will set it (and as the CPU backend's
// clock counts: a fixed step from the host's base, an adaptive one from the device's time).
template <class Real>
__global__ void moving_obstacle_poses(const DeviceClock<Real>* __restrict__ clock, bool adaptive, SimParams<Real> p) {
    wait_for_previous_kernel();
    const int k = int(blockIdx.x * blockDim.x + threadIdx.x);
    if (k >= p.obstacles.moving_count) return;
    const DeviceClock<Real>& c = *clock;
    double now, after;
    if (adaptive) {
        Real dt;
        int limiter;
        now = c.time;
        if (!next_adaptive_step(c, p, dt, limiter, after)) after = now;
    } else {
        now = c.base_time + double(static_cast<long long>(c.steps - c.base_steps)) * c.fixed_dt;
        after = c.base_time + double(static_cast<long long>(c.steps + 1 - c.base_steps)) * c.fixed_dt;
    }
    pose_pass(p.obstacles, k, now, after);
}

// The end of a density pass in the threads t of sorted particle t.particle, from its partial sums w
// of the fluid's weights: with obstacles their boundary particles bx (x, y, z, Psi_b / m;
// boundary.hpp) added, the partials folded, with moving obstacles theirs added, and rho, p and,
// into sv[i].w, 1 / rho written.
template <bool Boundary, bool Moving, unsigned Threads, class Real>
__device__ void end_density_pass(const ParticleThreads<Threads>& t, Real (&w)[ParticleThreads<Threads>::kPartials],
                                 Real4<Real> xi, const Real4<Real>* bx, const CellStarts& boundary_start,
                                 Real4<Real>* sv, Real* rho_out, Real* prs_out, const SimParams<Real>& p) {
    if constexpr (Boundary)
        t.for_each_pruned_neighbour(xi.x, xi.y, xi.z, p, boundary_start, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = bx[j];
            accumulate_boundary_density(w[k], norm2(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z), xj.w, p);
        });
    Real w_sum = t.fold(w);
    if (t.lane != 0) return;
    const unsigned i = t.particle;
    const Vec3<Real> x{xi.x, xi.y, xi.z};
    if constexpr (Moving) w_sum = add_moving_density(w_sum, x, p);  // after the fold (moving_obstacles.hpp)
    const Real rho = density_of(w_sum, x, p);
    rho_out[i] = rho;
    prs_out[i] = pressure_of(rho, p);
    sv[i].w = Real(1) / rho;
}

// Boundary: the obstacles' boundary particles bx count too (end_density_pass).
// Which fluid candidates lie within h goes to masks, for the step's later pair kernels.
template <class Real, unsigned Threads, bool Boundary, bool Moving>
__global__ void density_pressure(const Real4<Real>* __restrict__ sx, CellStarts cell_start,
                                 const Real4<Real>* __restrict__ bx, CellStarts boundary_start,
                                 Real4<Real>* __restrict__ sv, Real* __restrict__ rho_out, Real* __restrict__ prs_out,
                                 unsigned* __restrict__ masks, unsigned n, DeviceClock<Real>* __restrict__ clock,
                                 bool start, bool adaptive, SimParams<Real> p) {
    wait_for_previous_kernel();
    const ParticleThreads<Threads> t;
    if (start && t.particle == 0 && t.lane == 0) start_step(clock, p, adaptive);
    if (t.particle >= n) return;  // a particle's threads leave together
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    Real w[t.kPartials] = {};
    t.record_pruned_neighbours(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
        const Real4<Real> xj = sx[j];
        const Real gap = support_gap(norm2(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z), p.kernel);
        add_density_term(w[k], density_term_of_gap(gap, p));
        return gap;
    });
    end_density_pass<Boundary, Moving>(t, w, xi, bx, boundary_start, sv, rho_out, prs_out, p);
}

// Surface tension's normals (effects.hpp), into sn (w unused: one 16-byte load per neighbour).
template <class Real, unsigned Threads>
__global__ void surface_normals(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv,
                                CellStarts cell_start, const unsigned* __restrict__ masks,
                                Real4<Real>* __restrict__ sn, unsigned n, SimParams<Real> p) {
    wait_for_previous_kernel();
    const ParticleThreads<Threads> t;
    if (t.particle >= n) return;
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    Real nx[t.kPartials] = {}, ny[t.kPartials] = {}, nz[t.kPartials] = {};
    t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
        const Real4<Real> xj = sx[j];
        accumulate_normal(nx[k], ny[k], nz[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, sv[j].w, p);
    });
    const Real4<Real> ni{t.fold(nx), t.fold(ny), t.fold(nz), Real(0)};
    if (t.lane == 0) sn[i] = ni;
}

// density_pressure's work, a warp a particle, the warp of id t.particle: before its wait it reads
// the particle's position in id order (x, which the sort reads too: the same bits as its sorted
// copy) and finds its rows' places in the grid, so that after it only the grid's starts and the
// particle's sorted index (sorted_of, the sort's) stand between it and the candidates.
template <class Real, bool Boundary, bool Moving>
__global__ void __launch_bounds__(kBlock) density_pressure_warp(
    const Real3<Real>* __restrict__ x, const unsigned* __restrict__ sorted_of, const Real4<Real>* __restrict__ sx,
    CellStarts cell_start, const Real4<Real>* __restrict__ bx,
    CellStarts boundary_start, Real4<Real>* __restrict__ sv, Real* __restrict__ rho_out,
    Real* __restrict__ prs_out, unsigned* __restrict__ masks, unsigned n, DeviceClock<Real>* __restrict__ clock,
    bool start, bool adaptive, SimParams<Real> p) {
    const WarpParticle t;
    Real4<Real> xi{};
    GridKey first = 0, last = 0;
    if (t.particle < n) {
        const Real3<Real> x_id = x[t.particle];
        xi = {x_id.x, x_id.y, x_id.z, Real(0)};
        t.row_columns(xi.x, xi.y, xi.z, p, first, last);
    }
    wait_for_previous_kernel();
    if (start && t.particle == 0 && t.lane == 0) start_step(clock, p, adaptive);
    if (t.particle >= n) return;  // a particle's warp leaves together
    const unsigned i = sorted_of[t.particle];
    const WarpStream s = t.stream(first, last, cell_start);
    __shared__ Real block_terms[kBlock];
    Real* terms = block_terms + (threadIdx.x & ~(kWarp - 1));
    unsigned own_begin, own_end;
    s.partial_places(t.lane, own_begin, own_end);
    NeighbourMaskWriter mask(masks + (1ull * i * kSumLanes + (t.adds() ? t.lane : 0)), 1ull * n * kSumLanes,
                             ParticleThreads<kSumLanes>::kMaskWords);
    Real w = 0;
    // each round's candidate is loaded a round ahead: the load overlaps the round before it
    Real4<Real> xj_next = t.lane < s.length ? sx[s.candidate(t.lane)] : Real4<Real>{};
    for (unsigned base = 0; base < s.length; base += kWarp) {
        const unsigned c = base + t.lane;
        const Real4<Real> xj = xj_next;
        if (c + kWarp < s.length) xj_next = sx[s.candidate(c + kWarp)];
        Real term = 0;
        bool near = false;
        if (c < s.length) {
            const Real r2 = norm2(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z);
            term = density_term(r2, p);
            near = in_support(r2, p.kernel);
        }
        // the round's near terms, packed in order: a term outside the support is exactly 0
        // (kernels.hpp) and w is never -0, so the near ones alone give the other density kernels'
        // bits, and an adder's chain is its share's near terms, a fixed run of loads that pipelines
        // (a walk of the near bits would be a chain of their positions)
        const unsigned near_lanes = __ballot_sync(~0u, near);
        if (near) terms[__popc(near_lanes & low_bits(t.lane))] = term;
        __syncwarp();
        const unsigned lo = own_begin > base ? own_begin : base, hi = own_end < base + kWarp ? own_end : base + kWarp;
        if (t.adds() && lo < hi) {
            mask.append((near_lanes >> (lo - base)) & low_bits(hi - lo), hi - lo);
            const unsigned near_end = __popc(near_lanes & low_bits(hi - base));
#pragma unroll 4
            for (unsigned m = __popc(near_lanes & low_bits(lo - base)); m < near_end; ++m) add_density_term(w, terms[m]);
        }
        __syncwarp();
    }
    if (!t.adds()) return;
    mask.finish();
    Real partial_sum[1] = {w};
    end_density_pass<Boundary, Moving>(t.partial_thread(i), partial_sum, xi, bx, boundary_start, sv, rho_out, prs_out, p);
}

// Where the force pass puts a particle's result: integrated, the new state in id order and its
// next bins (finish_particle); with DFSPH, v* and XSPH's u (cell order) for the solves.
template <class Real>
struct ForcePassOut {
    const unsigned* sorted_ids;
    Real3<Real>* x;
    Real3<Real>* v;
    NextBins next;
    Real4<Real>* sw;
    Real4<Real>* su;
    unsigned long long* first_bad;
};

// The end of sorted particle i's force pass (one thread of it), from its summed force density f and
// XSPH's u: its acceleration, then the integration over the step's dt (clock->step_dt, which the
// warp layout's kernel loads at its start: a round trip off the end of its chain), or with
// DFSPH v*; v2 and a2 for the step's maxima.
template <unsigned Effects, class Real>
__device__ void end_force_pass(unsigned i, Real4<Real> xi, Real4<Real> vi, Real pi, Vec3<Real> f, Vec3<Real> u,
                               const ForcePassOut<Real>& out, const DeviceClock<Real>* clock, Real dt,
                               const SimParams<Real>& p, Real& v2, Real& a2) {
    Vec3<Real> xn{xi.x, xi.y, xi.z}, vn{vi.x, vi.y, vi.z};
    const Vec3<Real> a = acceleration<Effects>(f, xn, pi, vi.w, p);
    if (p.solves_pressure) {  // v* = v + dt a_nonpressure, for the solver; its drift kernel moves
        const Vec3<Real> w = kick(vn, a, dt);
        out.sw[i] = {w.x, w.y, w.z, Real(0)};
        out.su[i] = {u.x, u.y, u.z, Real(0)};
    } else {
        integrate<Effects>(xn, vn, a, u, dt, p);
        finish_particle(i, xn, vn, pi, out.sorted_ids, out.x, out.v, out.next, clock, out.first_bad, p);
        v2 = norm2(vn.x, vn.y, vn.z);
    }
    a2 = norm2(a.x, a.y, a.z);  // with DFSPH without pressure (dfsph.hpp); its v2: the drift's
}

// The end of a force pass in the threads t of sorted particle t.particle, from their partial sums
// s (force density x, y, z, then XSPH's u x, y, z): with obstacles their boundary particles' forces
// added, the partials folded, then in the particle's first thread the moving obstacles' forces
// added and end_force_pass.
template <unsigned Effects, unsigned Threads, class Real>
__device__ void end_force_sums(const ParticleThreads<Threads>& t, Real (&s)[6][ParticleThreads<Threads>::kPartials],
                               Real4<Real> xi, Real4<Real> vi, Real pi, const Real4<Real>* bx,
                               const CellStarts& boundary_start, const ForcePassOut<Real>& out,
                               const DeviceClock<Real>* clock, Real dt, const SimParams<Real>& p, Real& v2,
                               Real& a2) {
    if constexpr (has(Effects, kObstacles)) {
        const Real push = pi > Real(0) ? pi : Real(0);
        t.for_each_pruned_neighbour(xi.x, xi.y, xi.z, p, boundary_start, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = bx[j];
            accumulate_boundary_force<Effects>(s[0][k], s[1][k], s[2][k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z,
                                               vi.x, vi.y, vi.z, xj.w, push, vi.w, p);
        });
    }
    Vec3<Real> f{t.fold(s[0]), t.fold(s[1]), t.fold(s[2])};
    Vec3<Real> u{0, 0, 0};
    if constexpr (has(Effects, kXsph)) u = {t.fold(s[3]), t.fold(s[4]), t.fold(s[5])};
    if (t.lane != 0) return;
    if constexpr (has(Effects, kMeshesOrMotion)) {  // after the fold (moving_obstacles.hpp)
        const Vec3<Real> m = moving_force<Effects>(Vec3<Real>{xi.x, xi.y, xi.z}, Vec3<Real>{vi.x, vi.y, vi.z}, pi, vi.w, p);
        f = {f.x + m.x, f.y + m.y, f.z + m.z};
    }
    end_force_pass<Effects>(t.particle, xi, vi, pi, f, u, out, clock, dt, p, v2, a2);
}

// sn: the surface normals, read only with surface tension; bx, boundary_start: the obstacles'
// boundary particles, read only with obstacles; masks: the density kernel's.
// The seed's force kernel (pressure and viscosity) in float at one thread a particle: registers
// capped so that 8 blocks fit an SM, as they did before the masks.
template <class Real, unsigned Effects, unsigned Threads>
constexpr int kForceMinBlocks = (sizeof(Real) == 4 && Threads == 1 && (Effects & ~kViscosity) == 0) ? 8 : 1;

template <class Real, unsigned Effects, unsigned Threads>
__global__ void __launch_bounds__(kBlock, kForceMinBlocks<Real, Effects, Threads>) forces_integrate(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv,
                                 const Real4<Real>* __restrict__ sn, const Real* __restrict__ prs,
                                 CellStarts cell_start, const Real4<Real>* __restrict__ bx,
                                 CellStarts boundary_start,
                                 const unsigned* __restrict__ sorted_ids, Real3<Real>* __restrict__ x,
                                 Real3<Real>* __restrict__ v, NextBins next,
                                 Real4<Real>* __restrict__ sw, Real4<Real>* __restrict__ su,
                                 DeviceClock<Real>* __restrict__ clock, unsigned long long* __restrict__ first_bad,
                                 const unsigned* __restrict__ masks, unsigned n, bool adaptive, SimParams<Real> p) {
    wait_for_previous_kernel();
    const ParticleThreads<Threads> t;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const ForcePassOut<Real> out{sorted_ids, x, v, next, sw, su, first_bad};
    Real v2 = 0, a2 = 0;
    if (t.particle < n) {  // a particle's threads are all in or all out
        const unsigned i = t.particle;
        const Real4<Real> xi = sx[i], vi = sv[i];
        const Real pi = prs[i];
        constexpr bool normals = has(Effects, kSurfaceTension);
        const Real4<Real> ni = normals ? sn[i] : Real4<Real>{};
        // force density, XSPH's correction: partial sums
        PartialSums<Real, 6> s[P];
        t.for_each_marked_pair(xi.x, xi.y, xi.z, p, cell_start, masks, n, s, [&](unsigned j, PartialSums<Real, 6>& a) {
            const Real4<Real> xj = sx[j], vj = sv[j];
            const Real4<Real> nj = normals ? sn[j] : Real4<Real>{};
            accumulate_force<Effects>(a.v[0], a.v[1], a.v[2], a.v[3], a.v[4], a.v[5], xi.x - xj.x, xi.y - xj.y,
                                      xi.z - xj.z, vj.x - vi.x, vj.y - vi.y, vj.z - vi.z, ni.x - nj.x, ni.y - nj.y,
                                      ni.z - nj.z, pi, prs[j], vi.w, vj.w, p);
        });
        Real sums[6][P];
#pragma unroll
        for (unsigned k = 0; k < P; ++k)
#pragma unroll
            for (int c = 0; c < 6; ++c) sums[c][k] = s[k].v[c];
        // dt loaded here, not at the start: in the seed's kernel a register more across the loop spills
        end_force_sums<Effects>(t, sums, xi, vi, pi, bx, boundary_start, out, clock, clock->step_dt, p, v2, a2);
    }
    // the maxima only set adaptive steps; a step past t_end keeps those of the last one taken
    if (!adaptive || clock->step_dt == Real(0)) return;
    reduce_step_maxima(v2, a2, clock);
}

// forces_integrate's work, a warp a particle (its parameters too: the launch picks either).
template <class Real, unsigned Effects>
__global__ void __launch_bounds__(kBlock) forces_integrate_warp(
    const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sv, const Real4<Real>* __restrict__ sn,
    const Real* __restrict__ prs, CellStarts cell_start, const Real4<Real>* __restrict__ bx,
    CellStarts boundary_start, const unsigned* __restrict__ sorted_ids, Real3<Real>* __restrict__ x,
    Real3<Real>* __restrict__ v, NextBins next, Real4<Real>* __restrict__ sw, Real4<Real>* __restrict__ su,
    DeviceClock<Real>* __restrict__ clock, unsigned long long* __restrict__ first_bad,
    const unsigned* __restrict__ masks, unsigned n, bool adaptive, SimParams<Real> p) {
    const WarpParticle t;
    // before the wait, the particle's rows and where its marks lie: the sorted positions and the grid
    // come from the sort, before the kernel this one follows (wait_for_previous_kernel)
    Real4<Real> xi{};
    WarpStream s{};
    WarpParticle::MarkWords mark_words{};
    if (t.particle < n) {
        xi = sx[t.particle];
        s = t.stream(xi.x, xi.y, xi.z, p, cell_start);
        mark_words = t.mark_words(s, n);
    }
    wait_for_previous_kernel();
    const Real dt = clock->step_dt;
    const ForcePassOut<Real> out{sorted_ids, x, v, next, sw, su, first_bad};
    __shared__ ForceTerm<Real> block_terms[kBlock];
    Real v2 = 0, a2 = 0;
    if (t.particle < n) {  // a particle's warp is all in or all out
        const unsigned i = t.particle;
        const Real4<Real> vi = sv[i];
        const Real pi = prs[i];
        constexpr bool normals = has(Effects, kSurfaceTension);
        const Real4<Real> ni = normals ? sn[i] : Real4<Real>{};
        // partial lane's force density and XSPH's correction (lanes < kSumLanes)
        Real fx = 0, fy = 0, fz = 0, ux = 0, uy = 0, uz = 0;
        t.for_each_marked_round(
            s, mark_words, masks, n, block_terms + (threadIdx.x & ~(kWarp - 1)),
            [&](unsigned j) {
                const Real4<Real> xj = sx[j], vj = sv[j];
                const Real4<Real> nj = normals ? sn[j] : Real4<Real>{};
                return force_term<Effects>(xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, vj.x - vi.x, vj.y - vi.y,
                                           vj.z - vi.z, ni.x - nj.x, ni.y - nj.y, ni.z - nj.z, pi, prs[j], vi.w,
                                           vj.w, p);
            },
            [&](const ForceTerm<Real>& term) { add_force_term<Effects>(fx, fy, fz, ux, uy, uz, term); });
        if (t.adds()) {
            Real sums[6][1] = {{fx}, {fy}, {fz}, {ux}, {uy}, {uz}};
            end_force_sums<Effects>(t.partial_thread(t.particle), sums, xi, vi, pi, bx, boundary_start, out, clock, dt,
                                    p, v2, a2);
        }
    }
    // the maxima only set adaptive steps; a step past t_end keeps those of the last one taken
    if (!adaptive || dt == Real(0)) return;
    reduce_step_maxima(v2, a2, clock);
}

template <unsigned Threads, class Real>
void enqueue_density_in(const StepView<Real>& s, bool start) {
    const unsigned n = s.n;
    with_effects<kObstacles | kMeshesOrMotion>(s.effects, [&](auto effects) {
        constexpr bool boundary = has(decltype(effects)::value, kObstacles);
        constexpr bool moving = has(decltype(effects)::value, kMeshesOrMotion);
        if (s.warp) {
            const auto kernel = density_pressure_warp<Real, boundary, moving>;
            const unsigned pair_blocks = blocks_for(std::size_t(n) * kWarp);
            launch(s.stream, s.programmatic, kernel, pair_blocks, s.x, s.sorted_of, s.sx, s.cell_start, s.bx,
                   s.boundary_start, s.sv, s.rho, s.prs, s.masks, n, s.clock, start, s.adaptive, *s.p);
        } else {
            const auto kernel = density_pressure<Real, Threads, boundary, moving>;
            const unsigned pair_blocks = blocks_for(std::size_t(n) * Threads);
            launch(s.stream, s.programmatic, kernel, pair_blocks, s.sx, s.cell_start, s.bx, s.boundary_start, s.sv,
                   s.rho, s.prs, s.masks, n, s.clock, start, s.adaptive, *s.p);
        }
    });
}

template <unsigned Threads, class Real>
void enqueue_normals_in(const StepView<Real>& s) {
    const unsigned pair_blocks = blocks_for(std::size_t(s.n) * Threads);
    launch(s.stream, s.programmatic, surface_normals<Real, Threads>, pair_blocks, s.sx, s.sv, s.cell_start, s.masks,
           s.sn, s.n, *s.p);
}

template <unsigned Threads, class Real>
void enqueue_forces_in(const StepView<Real>& s) {
    const unsigned n = s.n;
    with_effects<kAllEffects>(s.effects, [&](auto effects) {
        constexpr unsigned kEffects = decltype(effects)::value;
        const auto kernel = s.warp ? forces_integrate_warp<Real, kEffects> : forces_integrate<Real, kEffects, Threads>;
        launch(s.stream, s.programmatic, kernel, blocks_for(std::size_t(n) * (s.warp ? kWarp : Threads)), s.sx, s.sv,
               s.sn, s.prs, s.cell_start, s.bx, s.boundary_start, s.sorted_ids, s.x, s.v, s.next, s.sw, s.su, s.clock,
               s.first_bad, s.masks, n, s.adaptive, *s.p);
    });
}

}  // namespace

template <class Real>
void enqueue_density(const StepView<Real>& s, bool start) {
    if (s.wide) enqueue_density_in<kSumLanes>(s, start);
    else enqueue_density_in<1>(s, start);
}

template <class Real>
void enqueue_moving_obstacle_poses(const StepView<Real>& s) {
    const int bodies = s.p->obstacles.moving_count;
    if (bodies > 0) launch(s.stream, s.programmatic, moving_obstacle_poses<Real>, blocks_for(std::size_t(bodies)), s.clock, s.adaptive, *s.p);
}

template <class Real>
void enqueue_normals(const StepView<Real>& s) {
    if (s.wide) enqueue_normals_in<kSumLanes>(s);
    else enqueue_normals_in<1>(s);
}

template <class Real>
void enqueue_forces(const StepView<Real>& s) {
    if (s.wide) enqueue_forces_in<kSumLanes>(s);
    else enqueue_forces_in<1>(s);
}

}  // namespace sphcore::gpu
