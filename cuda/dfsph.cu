// DFSPH on the CUDA backend (Bender & Koschier 2015, "Divergence-free smoothed particle
// hydrodynamics", SCA; the per-particle terms: cpp/include/sphcore/dfsph.hpp, shared with the CPU
// backend): its kernels and its sequence of passes, as a CudaPressureSolver (pressure_solver.cuh).
// Per step: the factor kernel (alpha_i); the divergence solve on sv; the force kernel without
// pressure, which writes v* (sw) and XSPH's u (su) instead of integrating; the density solve on sw;
// the drift (dfsph.hpp gives each pass's formula). A solve is a source kernel, then a conditional
// while node of the step's graph whose body is an apply kernel and a source kernel: each source
// kernel's last block decides (dfsph_done) whether the body runs again, so the iterations take no
// host round trip and no launches beyond their own. Each solve starts warm from the last step's
// pressures (Bender & Koschier 2017), which the sort carries into cell order (carried) and the
// drift back into id order. A step past advance()'s end (step_dt = 0) must change nothing: there
// every DFSPH kernel but the drift (which then moves nothing) leaves all as it was, and each solve
// stops at once. Its while nodes take plain dependencies: the step's kernels launch without
// programmatic dependent launch.
#include <cstdint>
#include <memory>
#include <stdexcept>

#include "fluid.cuh"
#include "pair_walk.cuh"
#include "pressure_solver.cuh"
#include "sphcore/dfsph.hpp"
#include "sphcore/effects.hpp"
#include "sphcore/stages.hpp"

namespace sphcore::gpu {
namespace {

// alpha_i and gs_i into sg[i] = (gs, alpha); its first thread starts both solves' counts.
template <class Real, unsigned Threads, bool Boundary>
__global__ void dfsph_factor_kernel(const Real4<Real>* __restrict__ sx, CellStarts cell_start,
                                    const unsigned* __restrict__ masks,
                                    const Real4<Real>* __restrict__ bx, CellStarts boundary_start,
                                    Real4<Real>* __restrict__ sg, SolveState* __restrict__ solves,
                                    const DeviceClock<Real>* __restrict__ clock, unsigned n, SimParams<Real> p) {
    const ParticleThreads<Threads> t;
    if (clock->step_dt == Real(0)) return;
    if (t.particle == 0 && t.lane == 0) solves[0].iterations = solves[1].iterations = 0;
    if (t.particle >= n) return;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    Real gx[P] = {}, gy[P] = {}, gz[P] = {}, g2[P] = {}, ox[P] = {}, oy[P] = {}, oz[P] = {};
    t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
        const Real4<Real> xj = sx[j];
        accumulate_dfsph_factor(gx[k], gy[k], gz[k], g2[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, p);
    });
    if constexpr (Boundary)
        t.for_each_pruned_neighbour(xi.x, xi.y, xi.z, p, boundary_start, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = bx[j];
            accumulate_boundary_gradient(ox[k], oy[k], oz[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, xj.w, p);
        });
    const Vec3<Real> g{t.fold(gx), t.fold(gy), t.fold(gz)};
    const Real g2_sum = t.fold(g2);
    const Vec3<Real> o{t.fold(ox), t.fold(oy), t.fold(oz)};
    if (t.lane != 0) return;
    const Vec3<Real> gs = static_gradient(o, Vec3<Real>{xi.x, xi.y, xi.z}, p);
    sg[i] = {gs.x, gs.y, gs.z, dfsph_alpha(g, g2_sum, gs, p)};
}

// Source pass of `solve` on the velocities vel (xyz): k[i], and the error summed into the solve's
// state; the grid's last block to finish decides whether the solve goes on (its while node's
// condition) and resets the sum for the next pass. A warm start's pass (warm) sets the solve's
// kappa[i] from the last step's instead, and decides nothing.
template <class Real, unsigned Threads>
__global__ void dfsph_source_kernel(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ vel,
                                    CellStarts cell_start, const unsigned* __restrict__ masks,
                                    const Real4<Real>* __restrict__ sg,
                                    const Real* __restrict__ rho, Real* __restrict__ k_out, Real* __restrict__ kappa,
                                    SolveState* __restrict__ state, DfsphSolve solve, bool warm,
                                    cudaGraphConditionalHandle go_on, const DeviceClock<Real>* __restrict__ clock,
                                    unsigned n, SimParams<Real> p) {
    const ParticleThreads<Threads> t;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const Real dt = clock->step_dt;
    unsigned long long error = 0;
    if (t.particle < n && dt > Real(0)) {
        const unsigned i = t.particle;
        const Real4<Real> xi = sx[i], vi = vel[i];
        Real div[P] = {};
        t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned k) {
            const Real4<Real> xj = sx[j], vj = vel[j];
            accumulate_dfsph_divergence(div[k], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, vi.x - vj.x, vi.y - vj.y,
                                        vi.z - vj.z, p);
        });
        const Real d = t.fold(div);
        if (t.lane == 0) {
            const Real4<Real> g = sg[i];
            const Real excess = dfsph_excess(solve, d, Vec3<Real>{vi.x, vi.y, vi.z}, Vec3<Real>{g.x, g.y, g.z}, rho[i], dt, p);
            if (warm) {
                kappa[i] = dfsph_warm_kappa(excess, kappa[i]);
            } else {
                const DfsphSource<Real> s = dfsph_source(excess, g.w, dt, p);
                k_out[i] = s.k;
                error = s.error;
            }
        }
    }
    if (warm) return;
    // the block's sum (integers: any order gives the same), one atomic per block
    for (int o = 16; o > 0; o >>= 1) error += __shfl_down_sync(0xffffffffu, error, o);
    __shared__ unsigned long long warp_error[kBlock / 32];
    __shared__ bool last_block;
    if ((threadIdx.x & 31) == 0) warp_error[threadIdx.x / 32] = error;
    __syncthreads();
    if (threadIdx.x == 0) {
        for (int w = 1; w < kBlock / 32; ++w) error += warp_error[w];
        atomicAdd(&state->error_sum, error);
        __threadfence();
        last_block = atomicAdd(&state->blocks_done, 1u) == gridDim.x - 1;
    }
    __syncthreads();
    if (!last_block || threadIdx.x != 0) return;
    __threadfence();
    const unsigned long long sum = atomicAdd(&state->error_sum, 0ull);  // every block's share is in
    const bool done = dt == Real(0) || dfsph_done(solve, state->iterations, sum, n, p);
    if (dt > Real(0)) state->last_error = sum;
    state->error_sum = 0;
    state->blocks_done = 0;
    if (!done) {
        ++state->iterations;
        ++state->iterations_total;
    }
    cudaGraphSetConditional(go_on, done ? 0u : 1u);
}

// Apply pass: vel[i] -= dt (sum_j m (k_i + k_j) grad W_ij + 2 k_i gs_i); with kappa, k_i also into it.
template <class Real, unsigned Threads>
__global__ void dfsph_apply_kernel(const Real4<Real>* __restrict__ sx, Real4<Real>* __restrict__ vel,
                                   CellStarts cell_start, const unsigned* __restrict__ masks,
                                   const Real4<Real>* __restrict__ sg,
                                   const Real* __restrict__ k, Real* __restrict__ kappa,
                                   const DeviceClock<Real>* __restrict__ clock, unsigned n, SimParams<Real> p) {
    const ParticleThreads<Threads> t;
    if (t.particle >= n || clock->step_dt == Real(0)) return;
    constexpr unsigned P = ParticleThreads<Threads>::kPartials;
    const unsigned i = t.particle;
    const Real4<Real> xi = sx[i];
    const Real ki = k[i];
    Real ax[P] = {}, ay[P] = {}, az[P] = {};
    t.for_each_marked_pruned_neighbour(xi.x, xi.y, xi.z, p, cell_start, masks, n, [&](unsigned j, unsigned q) {
        const Real4<Real> xj = sx[j];
        accumulate_dfsph_pressure(ax[q], ay[q], az[q], xi.x - xj.x, xi.y - xj.y, xi.z - xj.z, ki + k[j], p);
    });
    const Vec3<Real> a{t.fold(ax), t.fold(ay), t.fold(az)};
    if (t.lane != 0) return;
    const Real4<Real> g = sg[i], vi = vel[i];
    const Vec3<Real> v = dfsph_apply(Vec3<Real>{vi.x, vi.y, vi.z}, a, ki, Vec3<Real>{g.x, g.y, g.z}, clock->step_dt);
    vel[i] = {v.x, v.y, v.z, vi.w};
    if (kappa) kappa[i] += ki;
}

// DFSPH's step end: the pressure rho^2 (kappa + kappa_v), the drift with the solved velocity sw and
// u (su); both kappas into id order for the next step.
template <class Real, unsigned Effects>
__global__ void dfsph_drift_kernel(const Real4<Real>* __restrict__ sx, const Real4<Real>* __restrict__ sw,
                                   const Real4<Real>* __restrict__ su, const Real* __restrict__ rho,
                                   const Real* __restrict__ kappa,
                                   const Real* __restrict__ kappa_v, Real* __restrict__ kappa_id,
                                   Real* __restrict__ kappa_v_id, Real* __restrict__ prs,
                                   const unsigned* __restrict__ sorted_ids,
                                   Real3<Real>* __restrict__ x, Real3<Real>* __restrict__ v,
                                   NextBins next, DeviceClock<Real>* __restrict__ clock,
                                   unsigned long long* __restrict__ first_bad, unsigned n, bool adaptive,
                                   SimParams<Real> p) {
    const unsigned s = blockIdx.x * blockDim.x + threadIdx.x;
    Real v2 = 0;
    const Real dt = clock->step_dt;
    if (s < n) {
        const Real pressure = rho[s] * rho[s] * (kappa[s] + kappa_v[s]);
        prs[s] = pressure;
        const Real4<Real> xs = sx[s], w = sw[s], u = su[s];
        Vec3<Real> xn{xs.x, xs.y, xs.z}, vn{w.x, w.y, w.z};
        drift<Effects>(xn, vn, Vec3<Real>{u.x, u.y, u.z}, dt, p);
        finish_particle(s, xn, vn, pressure, sorted_ids, x, v, next, clock, first_bad, p);
        kappa_id[sorted_ids[s]] = kappa[s];  // the next step's warm starts
        kappa_v_id[sorted_ids[s]] = kappa_v[s];
        v2 = norm2(vn.x, vn.y, vn.z);
    }
    if (!adaptive || dt == Real(0)) return;
    reduce_step_maxima(v2, Real(0), clock);  // the acceleration's maximum: the force kernel's
}

template <class Real>
class DfsphSolver final : public CudaPressureSolver<Real> {
public:
    DfsphSolver(const SimParams<Real>& p, cudaStream_t stream) : divergence_free_(p.dfsph_divergence_free) {
        body_stream_.create();
        solves_.allocate(kSolveStates);
        CUDA_CHECK(cudaMemsetAsync(solves_.get(), 0, kSolveStates * sizeof(SolveState), stream));
    }

    bool programmatic_launch() const override { return false; }

    // The factors, then (dfsph_divergence_free) the divergence solve on the sorted velocities sv.
    void after_density(const StepView<Real>& s) override {
        if (s.wide) factors_and_divergence<kSumLanes>(s);
        else factors_and_divergence<1>(s);
    }
    // The density solve on v* (sw), then the drift, which ends the step as the force pass would.
    void after_forces(const StepView<Real>& s) override {
        if (s.wide) density_and_drift<kSumLanes>(s);
        else density_and_drift<1>(s);
    }

    void resize(std::size_t n) override {
        for (DeviceBuffer<Real4<Real>>* b : {&sg_, &sw_, &su_}) b->allocate(n);
        for (DeviceBuffer<Real>* b : {&k_, &kappa_, &kappa_v_, &kappa_id_, &kappa_v_id_}) b->allocate(n);
    }
    void clear_warm_start(std::size_t n, cudaStream_t stream) override {  // no pressure to warm-start from
        for (DeviceBuffer<Real>* b : {&kappa_id_, &kappa_v_id_}) CUDA_CHECK(cudaMemsetAsync(b->get(), 0, n * sizeof(Real), stream));
    }
    std::size_t memory() const override {
        return sg_.bytes() + sw_.bytes() + su_.bytes() + k_.bytes() + kappa_.bytes() + kappa_v_.bytes() +
               kappa_id_.bytes() + kappa_v_id_.bytes();
    }

    SortCarried<Real> carried() const override {
        return {{kappa_id_.get(), kappa_v_id_.get()}, {kappa_.get(), kappa_v_.get()}};
    }
    Real4<Real>* predicted_velocity() const override { return sw_.get(); }
    Real4<Real>* predicted_xsph() const override { return su_.get(); }

    const SolveState* solve_states() const override { return solves_.get(); }
    // The last step's solves (divergence, density), as PressureSolveStats.
    void read_stats(const SolveState (&s)[kSolveStates], std::size_t n_particles, PressureSolveStats& stats) const override {
        const std::uint64_t n = n_particles;
        stats.divergence_iterations = s[0].iterations;
        stats.divergence_error = divergence_free_ ? mean_error(s[0].last_error, n) : 0.0;
        stats.divergence_iterations_total = s[0].iterations_total;
        stats.density_iterations = s[1].iterations;
        stats.density_error = mean_error(s[1].last_error, n);
        stats.density_iterations_total = s[1].iterations_total;
    }

    void read_warm_start(Field f, Real* out, std::size_t n) const override {
        CUDA_CHECK(cudaMemcpy(out, (f == Field::DensityWarmStart ? kappa_id_ : kappa_v_id_).get(), n * sizeof(Real),
                              cudaMemcpyDeviceToHost));
    }
    void set_warm_start(const Real* kappa, const Real* kappa_v, std::size_t n) override {
        CUDA_CHECK(cudaMemcpy(kappa_id_.get(), kappa, n * sizeof(Real), cudaMemcpyHostToDevice));
        CUDA_CHECK(cudaMemcpy(kappa_v_id_.get(), kappa_v, n * sizeof(Real), cudaMemcpyHostToDevice));
    }

private:
    template <unsigned Threads>
    void factors_and_divergence(const StepView<Real>& s) {
        const unsigned n = s.n;
        with_effects<kObstacles>(s.effects, [&](auto effects) {
            launch(s.stream, s.programmatic, dfsph_factor_kernel<Real, Threads, has(decltype(effects)::value, kObstacles)>,
                   blocks_for(std::size_t(n) * Threads), s.sx, s.cell_start, s.masks, s.bx, s.boundary_start, sg_.get(),
                   solves_.get(), s.clock, n, *s.p);
        });
        if (divergence_free_) enqueue_solve<Threads>(s, DfsphSolve::Divergence, s.sv, kappa_v_.get());
    }

    template <unsigned Threads>
    void density_and_drift(const StepView<Real>& s) {
        const unsigned n = s.n;
        enqueue_solve<Threads>(s, DfsphSolve::Density, sw_.get(), kappa_.get());
        with_effects<kObstacles | kMeshesOrMotion>(s.effects, [&](auto effects) {
            launch(s.stream, s.programmatic, dfsph_drift_kernel<Real, decltype(effects)::value>, blocks_for(n), s.sx,
                   sw_.get(), su_.get(), s.rho, kappa_.get(), kappa_v_.get(), kappa_id_.get(), kappa_v_id_.get(), s.prs,
                   s.sorted_ids, s.x, s.v, s.next, s.clock, s.first_bad, n, s.adaptive, *s.p);
        });
    }

    // One solve (dfsph.hpp) on the velocities vel, captured into the step's graph: the warm start
    // (kappa from the last step's, and an apply pass of it), a source pass, then a while node whose
    // body is an apply pass (adding k to kappa) and a source pass; each source pass sets the node's
    // condition (dfsph_source_kernel).
    template <unsigned Threads>
    void enqueue_solve(const StepView<Real>& s, DfsphSolve solve, Real4<Real>* vel, Real* kappa) {
        const unsigned n = s.n, blocks = blocks_for(std::size_t(n) * Threads);
        const cudaStream_t stream = s.stream;
        const SimParams<Real>& p = *s.p;
        SolveState* state = solves_.get() + (solve == DfsphSolve::Density ? 1 : 0);
        cudaStreamCaptureStatus status = cudaStreamCaptureStatusNone;
        cudaGraph_t graph = nullptr;
        const cudaGraphNode_t* deps = nullptr;
        const cudaGraphEdgeData* edges = nullptr;
        std::size_t n_deps = 0;
        CUDA_CHECK(cudaStreamGetCaptureInfo(stream, &status, nullptr, &graph, &deps, &edges, &n_deps));
        if (status != cudaStreamCaptureStatusActive) throw std::logic_error("a DFSPH solve is enqueued only into a graph");
        cudaGraphConditionalHandle go_on = 0;
        CUDA_CHECK(cudaGraphConditionalHandleCreate(&go_on, graph, 0, cudaGraphCondAssignDefault));
        const auto source = [&](cudaStream_t on, bool warm) {
            launch(on, false, dfsph_source_kernel<Real, Threads>, blocks, s.sx, vel, s.cell_start, s.masks, sg_.get(),
                   s.rho, k_.get(), kappa, state, solve, warm, go_on, s.clock, n, p);
        };
        source(stream, true);
        launch(stream, false, dfsph_apply_kernel<Real, Threads>, blocks, s.sx, vel, s.cell_start, s.masks, sg_.get(),
               static_cast<const Real*>(kappa), static_cast<Real*>(nullptr), s.clock, n, p);
        source(stream, false);
        CUDA_CHECK(cudaStreamGetCaptureInfo(stream, &status, nullptr, &graph, &deps, &edges, &n_deps));
        cudaGraphNodeParams params = {};
        params.type = cudaGraphNodeTypeConditional;
        params.conditional.handle = go_on;
        params.conditional.type = cudaGraphCondTypeWhile;
        params.conditional.size = 1;
        cudaGraphNode_t node = nullptr;
        CUDA_CHECK(cudaGraphAddNode(&node, graph, deps, edges, n_deps, &params));
        CUDA_CHECK(cudaStreamUpdateCaptureDependencies(stream, &node, nullptr, 1, cudaStreamSetCaptureDependencies));
        cudaGraph_t body = params.conditional.phGraph_out[0];
        CUDA_CHECK(cudaStreamBeginCaptureToGraph(body_stream_, body, nullptr, nullptr, 0, cudaStreamCaptureModeThreadLocal));
        try {
            launch(body_stream_, false, dfsph_apply_kernel<Real, Threads>, blocks, s.sx, vel, s.cell_start, s.masks,
                   sg_.get(), k_.get(), kappa, s.clock, n, p);
            source(body_stream_, false);
        } catch (...) {
            cudaStreamEndCapture(body_stream_, &body);
            throw;
        }
        CUDA_CHECK(cudaStreamEndCapture(body_stream_, &body));
    }

    bool divergence_free_;  // the divergence solve at each step's start
    // cell order: (gs, alpha), the solved velocity v* and XSPH's u, the source pass's k and the
    // density and divergence solves' pressures kappa, kappa_v; the same two in id order between
    // steps (the warm starts); both solves' states; the stream that captures their loop bodies
    DeviceBuffer<Real4<Real>> sg_, sw_, su_;
    DeviceBuffer<Real> k_, kappa_, kappa_v_, kappa_id_, kappa_v_id_;
    DeviceBuffer<SolveState> solves_;
    Stream body_stream_;
};

}  // namespace

template <class Real>
std::unique_ptr<CudaPressureSolver<Real>> make_dfsph_solver(const SimParams<Real>& p, cudaStream_t stream) {
    return std::make_unique<DfsphSolver<Real>>(p, stream);
}
template std::unique_ptr<CudaPressureSolver<float>> make_dfsph_solver(const SimParams<float>&, cudaStream_t);
template std::unique_ptr<CudaPressureSolver<double>> make_dfsph_solver(const SimParams<double>&, cudaStream_t);

}  // namespace sphcore::gpu
