// The CUDA backend's host solver: its state, the step's order of passes, the graphs that replay
// them, the checks between runs of steps, and the Solver interface (solver.hpp). Each stage is its
// own file: the sort (sort.cu), the fluid's passes (fluid.cu, in pair_walk.cuh's thread layouts),
// the pressure solver (pressure_solver.cuh: WCSPH, or DFSPH in dfsph.cu), foam (foam.cu).
// Per step (after the CUDA samples' `particles`, Green 2008):
//   1. the counting sort by grid column (sort.cuh): the last step's force kernel binned each
//      particle; the sort puts the state into cell order, particles of a column in id order
//   2. density and pressure of each sorted particle (fluid.cuh), which also records each
//      particle's neighbours within h for the later pair kernels
//   3. the pressure solver's passes after the density (DFSPH: its factors and divergence solve)
//   (4. with surface tension or foam, the surface normals of each sorted particle: effects.hpp)
//   5. forces, integration and walls; the result is scattered back to particle-id order, each
//      particle binned for the next step's sort
//   6. the pressure solver's passes after the forces (DFSPH: its density solve and the drift)
//   (7. with foam, its pass on the step's start state (foam.hpp): potentials and emission counts,
//      the diffuse particles moved, the survivors compacted and the new ones appended, by scans)
// Steps are captured in CUDA graphs of 2^k steps and replayed; step(n) does no host round trip
// between its checks (scene.check_every steps apart), each one launch and one synchronisation.
// The renderer can take the positions without a host round trip (write_positions_to_gl_buffer:
// CUDA-OpenGL interop, a device-to-device copy into its vertex buffer).
// Physics: cpp/include/sphcore/stages.hpp, shared with the CPU backend.
#include <cuda_runtime.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "device.cuh"
#include "fluid.cuh"
#include "foam.cuh"
#include "pressure_solver.cuh"
#include "sphcore/step_passes.hpp"
#include "sort.cuh"
#include "sphcore/boundary.hpp"
#include "sphcore/obstacle_loads.hpp"
#include "sphcore/foam.hpp"
#include "sphcore/grid.hpp"
#include "sphcore/solver.hpp"
#include "sphcore/stages.hpp"
#include "step.cuh"

// The one CUDA-OpenGL call needed (cudart's, from cuda_gl_interop.h, which would need the GL headers
// for its GLuint, an unsigned int); the mapping calls are in cuda_runtime_api.h.
extern "C" cudaError_t CUDARTAPI cudaGraphicsGLRegisterBuffer(cudaGraphicsResource** resource, unsigned int buffer,
                                                             unsigned int flags);

namespace sphcore {
namespace gpu {
namespace {

// Graphs of 1, 2, 4, ... 2^(kGraphRungs - 1) steps: a run of steps launches one graph a set bit of
// its count, so each graph launch (and the boundary between two, where the next graph's first
// kernel cannot start early) is shared by many steps of a small scene.
constexpr int kGraphRungs = 11;

// What the host reads after a run of steps: the clock, the first non-finite values' steps and
// ids, and the pressure solver's solves' states, gathered by one thread into pinned host memory,
// so that a check costs one launch and one synchronisation, not a synchronous copy per buffer.
template <class Real>
struct StepChecks {
    DeviceClock<Real> clock;
    unsigned long long first_bad[3];
    SolveState solves[kSolveStates];
};
template <class Real>
__global__ void gather_step_checks(StepChecks<Real>* __restrict__ out, const DeviceClock<Real>* __restrict__ clock,
                                   const unsigned long long* __restrict__ first_bad,
                                   const SolveState* __restrict__ solves) {
    out->clock = *clock;
    for (int k = 0; k < 3; ++k) out->first_bad[k] = first_bad[k];
    if (solves)
        for (int k = 0; k < kSolveStates; ++k) out->solves[k] = solves[k];
}

__global__ void probe_kernel() {}

// Positions in float32 for a renderer's vertex buffer (float64 solvers).
__global__ void positions_to_float(const Real3<double>* __restrict__ x, float* __restrict__ out, unsigned n) {
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    const Real3<double> xi = x[i];
    out[3 * i] = float(xi.x);
    out[3 * i + 1] = float(xi.y);
    out[3 * i + 2] = float(xi.z);
}

// --- the solver -----------------------------------------------------------------------------

template <class Real>
class CudaSolver final : public Solver {
public:
    CudaSolver(const SceneConfig& scene, const Real* positions, const Real* velocities, std::size_t n)
        : p_(make_params<Real>(scene)),
          dt_(scene.time_step),
          check_every_(scene.check_every > 0 ? scene.check_every : 1),
          adaptive_(scene.adaptive),
          effects_(scene.effects),
          normals_(needs_normals(scene.effects)),
          n_obstacles_(scene.obstacles.size()) {
        std::string why;
        if (!cuda_usable(why)) throw std::runtime_error("the CUDA backend cannot run here: " + why);
        stream_.create();
        pressure_ = make_cuda_pressure_solver<Real>(scene.pressure_solver, p_, stream_);
        int device = 0;
        CUDA_CHECK(cudaGetDevice(&device));
        CUDA_CHECK(cudaDeviceGetAttribute(&sm_count_, cudaDevAttrMultiProcessorCount, device));
        CUDA_CHECK(cudaDeviceGetAttribute(&sm_threads_, cudaDevAttrMaxThreadsPerMultiProcessor, device));
        threads_per_particle_ = threads_per_particle_setting();
        const GridShape grid = make_grid_shape(scene);
        sort_ = std::make_unique<ParticleSort<Real>>(GridKey(grid.columns()), grid_is_tiled(grid), sm_count_, stream_);
        clock_.allocate(1);
        first_bad_.allocate(3);
        checks_.allocate();
        host_clock_ = DeviceClock<Real>{0, 0.0, 0.0, p_.dt, kLimitMax, Real(0), Real(0), p_.dt, 0.0, 0, scene.time_step};
        if (has(effects_, kObstacles)) {
            host_boundary_ = make_boundary<Real>(scene, p_);
            boundary_.upload(host_boundary_);
            host_obstacles_ = make_obstacle_set<Real>(scene, host_boundary_.psi_over_m_given);
            p_.obstacles = obstacles_.upload(host_obstacles_);
        }
        if (has(scene.effects, kFoam)) foam_ = std::make_unique<Foam<Real>>(make_foam_params<Real>(scene));
        load(positions, velocities, n);
    }

    ~CudaSolver() override {
        for (const auto& [name, resource] : gl_buffers_) cudaGraphicsUnregisterResource(resource);
        drop_graphs();
    }

    // Runs in chunks of check_every steps; after each, one read of the clock and the non-finite flags.
    void step(std::int64_t n) override {
        for (std::int64_t done = 0; done < n;) {
            const std::int64_t chunk = std::min<std::int64_t>(n - done, check_every_);
            launch_steps(chunk);
            done += chunk;
        }
    }

    void advance(double duration) override {
        if (!adaptive_) {
            step(std::llround(duration / dt_));
            return;
        }
        const double t_end = host_clock_.time + duration;
        set_t_end(t_end);
        try {
            while (host_clock_.time < t_end) {
                // enough steps at the last dt; a step past t_end has dt = 0 and changes nothing
                const double left = (t_end - host_clock_.time) / double(host_clock_.dt > Real(0) ? host_clock_.dt : p_.dt);
                launch_steps(std::min<std::int64_t>(check_every_, std::max<std::int64_t>(1, std::int64_t(std::ceil(left)))));
            }
        } catch (...) {
            set_t_end(0.0);
            throw;
        }
        set_t_end(0.0);
    }

    double last_dt() const override { return double(host_clock_.dt); }
    int last_limiter() const override { return host_clock_.limiter; }

    void read(Field f, void* dst) const override {
        Real* out = static_cast<Real*>(dst);
        const std::size_t n = n_;
        if (f == Field::Positions || f == Field::Velocities) {  // id order, packed (n, 3)
            static_assert(sizeof(Real3<Real>) == 3 * sizeof(Real), "Real3 must be packed");
            CUDA_CHECK(cudaMemcpy(out, (f == Field::Positions ? fluid_.x : fluid_.v).get(), n * sizeof(Real3<Real>),
                                  cudaMemcpyDeviceToHost));
            return;
        }
        if (f == Field::DensityWarmStart || f == Field::DivergenceWarmStart) {  // id order, between steps
            pressure_->read_warm_start(f, out, n);
            return;
        }
        // densities and pressures live in cell order: scatter by the sorted ids
        std::vector<unsigned> ids(n);
        std::vector<Real> values(n);
        CUDA_CHECK(cudaMemcpy(ids.data(), sort_->sorted_ids(), n * sizeof(unsigned), cudaMemcpyDeviceToHost));
        CUDA_CHECK(cudaMemcpy(values.data(), (f == Field::Densities ? fluid_.rho : fluid_.prs).get(), n * sizeof(Real),
                              cudaMemcpyDeviceToHost));
        for (std::size_t i = 0; i < n; ++i) out[ids[i]] = values[i];
    }

    void set_state(const void* positions, const void* velocities, std::size_t n) override {
        load(static_cast<const Real*>(positions), static_cast<const Real*>(velocities), n);
    }

    void set_warm_start(const void* kappa, const void* kappa_v) override {
        pressure_->set_warm_start(static_cast<const Real*>(kappa), static_cast<const Real*>(kappa_v), n_);
    }
    std::pair<double, double> step_maxima() const override {
        return {double(host_clock_.v2max), double(host_clock_.a2max)};
    }
    void set_step_maxima(double v2max, double a2max) override {
        host_clock_.v2max = Real(v2max);
        host_clock_.a2max = Real(a2max);
        host_clock_.dt = adaptive_ ? step_limit(host_clock_.v2max, host_clock_.a2max, p_.dt, p_, host_clock_.limiter) : p_.dt;
        write_clock();
    }

    std::size_t n_particles() const override { return n_; }
    Precision precision() const override { return sizeof(Real) == 4 ? Precision::Float32 : Precision::Float64; }
    std::string backend() const override { return "cuda"; }
    std::string step_layout() const override {
        const std::string threads = std::to_string(wide_ ? kSumLanes : 1u) + (wide_ ? " threads" : " thread") + " a particle";
        return (warp_ ? "graph of kernels: a warp a particle (density, forces), " + threads + " (the other pair kernels)"
                      : "graph of kernels: " + threads) +
               (sort_->tiled() ? "; sort: radix, tiles" : sort_->listed() ? "; sort in one kernel" : "; sort: scan, binning, reorder");
    }
    double time() const override {
        return adaptive_ ? host_clock_.time : clock_time_ + double(steps_ - clock_steps_) * dt_;
    }
    std::vector<double> obstacle_loads() const override {
        if (!has(effects_, kObstacles)) return {};
        // the last force pass's inputs, copied back; the moving bodies' poses and frames too
        const std::size_t n = n_;
        std::vector<Real4<Real>> sx(n), sv(n);
        std::vector<Real> prs(n);
        if (n > 0) {
            CUDA_CHECK(cudaMemcpy(sx.data(), fluid_.sx.get(), n * sizeof(Real4<Real>), cudaMemcpyDeviceToHost));
            CUDA_CHECK(cudaMemcpy(sv.data(), fluid_.sv.get(), n * sizeof(Real4<Real>), cudaMemcpyDeviceToHost));
            CUDA_CHECK(cudaMemcpy(prs.data(), fluid_.prs.get(), n * sizeof(Real), cudaMemcpyDeviceToHost));
        }
        std::vector<Real> x(n), y(n), z(n), vx(n), vy(n), vz(n), inv_rho(n);
        for (std::size_t i = 0; i < n; ++i) {
            x[i] = sx[i].x; y[i] = sx[i].y; z[i] = sx[i].z;
            vx[i] = sv[i].x; vy[i] = sv[i].y; vz[i] = sv[i].z; inv_rho[i] = sv[i].w;
        }
        ObstacleSet<Real>& set = host_obstacles_;
        if (!set.poses.empty()) {
            CUDA_CHECK(cudaMemcpy(set.poses.data(), obstacles_.poses.get(), set.poses.size() * sizeof(BodyPose), cudaMemcpyDeviceToHost));
            CUDA_CHECK(cudaMemcpy(set.frames.data(), obstacles_.frames.get(), set.frames.size() * sizeof(BodyFrame<Real>),
                                  cudaMemcpyDeviceToHost));
        }
        const FluidSnapshot<Real> fluid{x.data(), y.data(), z.data(), vx.data(), vy.data(), vz.data(), prs.data(), inv_rho.data(), n};
        return sphcore::obstacle_loads(effects_, n_obstacles_, p_, host_boundary_, set.host_view(), fluid);
    }
    std::int64_t steps() const override { return steps_; }
    void set_clock(std::int64_t steps, double time) override {
        steps_ = clock_steps_ = steps;
        clock_time_ = time;
        host_clock_.steps = host_clock_.base_steps = static_cast<unsigned long long>(steps);
        host_clock_.time = host_clock_.base_time = time;
        write_clock();
    }
    std::vector<std::pair<std::string, std::size_t>> memory() const override {
        return {{"state", fluid_.bytes() + pressure_->memory()}, {"sort", sort_->sort_bytes()},
                {"grid", sort_->grid_bytes()}, {"obstacles", boundary_.bytes() + obstacles_.bytes()}, {"foam", foam_ ? foam_->bytes() : 0}};
    }

    std::size_t n_diffuse() const override { return foam_ ? foam_->n_diffuse() : 0; }
    void read_diffuse(void* dst) const override {
        if (foam_) foam_->read_diffuse(dst);
    }
    void set_diffuse(const void* src, std::size_t m) override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        foam_->set_diffuse(src, m);
    }
    void read_foam_potentials(void* dst) const override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        foam_->read_potentials(dst, n_);
    }
    PressureSolveStats pressure_solve_stats() const override { return stats_; }
    void write_positions_to_gl_buffer(unsigned gl_buffer) override {
        // registered once a buffer (registering is a slow driver call, too slow for every frame);
        // the renderer releases it (release_gl_buffer) before it deletes or replaces the buffer
        auto found = gl_buffers_.find(gl_buffer);
        if (found == gl_buffers_.end()) {
            cudaGraphicsResource* r = nullptr;
            CUDA_CHECK(cudaGraphicsGLRegisterBuffer(&r, gl_buffer, cudaGraphicsRegisterFlagsWriteDiscard));
            found = gl_buffers_.emplace(gl_buffer, r).first;
        }
        cudaGraphicsResource* resource = found->second;
        CUDA_CHECK(cudaGraphicsMapResources(1, &resource, stream_));
        void* dst = nullptr;
        std::size_t size = 0;
        cudaError_t e = cudaGraphicsResourceGetMappedPointer(&dst, &size, resource);
        const std::size_t bytes = n_ * 3 * sizeof(float);
        if (e == cudaSuccess && size < bytes) {
            cudaGraphicsUnmapResources(1, &resource, stream_);
            throw std::invalid_argument("the OpenGL buffer holds " + std::to_string(size) + " bytes; the positions need " +
                                        std::to_string(bytes));
        }
        if (e == cudaSuccess) {
            if constexpr (sizeof(Real) == 4) {
                e = cudaMemcpyAsync(dst, fluid_.x.get(), bytes, cudaMemcpyDeviceToDevice, stream_);
            } else {
                positions_to_float<<<blocks_for(n_), kBlock, 0, stream_>>>(fluid_.x.get(), static_cast<float*>(dst), unsigned(n_));
                e = cudaGetLastError();
            }
        }
        const cudaError_t unmapped = cudaGraphicsUnmapResources(1, &resource, stream_);  // orders GL after the copy
        check_cuda(e, "the copy of the positions into the OpenGL buffer");
        check_cuda(unmapped, "cudaGraphicsUnmapResources");
    }
    void release_gl_buffer(unsigned gl_buffer) override {
        const auto found = gl_buffers_.find(gl_buffer);
        if (found == gl_buffers_.end()) return;
        cudaGraphicsResource* resource = found->second;
        gl_buffers_.erase(found);
        CUDA_CHECK(cudaGraphicsUnregisterResource(resource));
    }
    std::pair<std::uint64_t, std::uint64_t> foam_counts() const override {
        if (!foam_) return {0, 0};
        return foam_->counts();
    }

private:
    void load(const Real* positions, const Real* velocities, std::size_t n) {
        if (n == 0) throw std::invalid_argument("the CUDA backend needs at least one particle");
        if (n >= (std::size_t(1) << 31)) throw std::invalid_argument("too many particles for the CUDA backend (at most 2^31 - 1)");
        if (n != n_) {
            drop_graphs();
            n_ = n;
            // kSumLanes threads a particle while they fit on the device at once (ParticleThreads), and
            // in small scenes, whose warps a particle fill at most 4/5 of it, the density and force
            // kernels a warp a particle (WarpParticle: faster than four threads a particle below
            // about that size, slower above) and, where the grid is small too, the sort in one
            // kernel (sort_listed_columns, which wins over the general sort in small scenes)
            const std::size_t resident = std::size_t(sm_count_) * std::size_t(sm_threads_);
            const bool small = n * kWarp * 5 <= resident * 4;
            warp_ = threads_per_particle_ ? threads_per_particle_ == kWarp : small;
            wide_ = threads_per_particle_ ? threads_per_particle_ > 1 : n * kSumLanes <= resident;
            fluid_.resize(n, normals_);
            pressure_->resize(n);
            if (foam_) foam_->resize(n, stream_);
            sort_->resize(n, small, warp_, neighbour_mask_bytes(n, wide_));
        }
        CUDA_CHECK(cudaMemcpy(fluid_.x.get(), positions, n * sizeof(Real3<Real>), cudaMemcpyHostToDevice));
        CUDA_CHECK(cudaMemcpy(fluid_.v.get(), velocities, n * sizeof(Real3<Real>), cudaMemcpyHostToDevice));
        pressure_->clear_warm_start(n, stream_);
        // the counts of a step's binning are zeroed by the reorder; these may be a last step's
        sort_->clear_counts(stream_);
        bin_state();
        clear_nonfinite_flags();
        initial_step_maxima(velocities, n, p_, host_clock_.v2max, host_clock_.a2max);
        host_clock_.steps = static_cast<unsigned long long>(steps_);
        host_clock_.dt = adaptive_ ? step_limit(host_clock_.v2max, host_clock_.a2max, p_.dt, p_, host_clock_.limiter) : p_.dt;
        write_clock();
        // densities and pressures of the new state, without advancing it; the sort takes up the
        // bins, so the state is binned again for the first step's sort
        enqueue_sort_and_density(view(), false);
        bin_state();
        CUDA_CHECK(cudaStreamSynchronize(stream_));
    }

    // The keys and ranks of the state as it is (a step's last kernel bins the next state).
    void bin_state() { sort_->bin(fluid_.x.get(), unsigned(n_), p_, stream_); }

    // The step's arrays and settings as its passes take them (step.cuh).
    StepView<Real> view() const {
        StepView<Real> s{};
        s.stream = stream_;
        s.programmatic = pressure_->programmatic_launch();
        s.n = unsigned(n_);
        s.wide = wide_;
        s.warp = warp_;
        s.effects = effects_;
        s.adaptive = adaptive_;
        s.p = &p_;
        s.x = fluid_.x.get();
        s.v = fluid_.v.get();
        s.sx = fluid_.sx.get();
        s.sv = fluid_.sv.get();
        s.sn = fluid_.sn.get();
        s.rho = fluid_.rho.get();
        s.prs = fluid_.prs.get();
        s.sorted_ids = sort_->sorted_ids();
        s.sorted_of = sort_->sorted_of();
        s.cell_start = sort_->cell_start();
        s.masks = sort_->masks();
        s.next = sort_->next_bins();
        s.bx = boundary_.x.get();
        s.boundary_start = boundary_.starts();
        s.clock = clock_.get();
        s.first_bad = first_bad_.get();
        s.sw = pressure_->predicted_velocity();
        s.su = pressure_->predicted_xsph();
        return s;
    }

    void write_clock() {
        CUDA_CHECK(cudaMemcpy(clock_.get(), &host_clock_, sizeof(host_clock_), cudaMemcpyHostToDevice));
    }
    void set_t_end(double t_end) {
        host_clock_.t_end = t_end;
        CUDA_CHECK(cudaMemcpy(&clock_.get()->t_end, &t_end, sizeof(t_end), cudaMemcpyHostToDevice));
    }

    // `count` steps (graph replays), then the check: one gather, one synchronisation, the clock,
    // the solves and the non-finite flags read from pinned memory.
    void launch_steps(std::int64_t count) {
        if (count <= 0) return;
        constexpr int top = kGraphRungs - 1;
        for (; count >= (std::int64_t(1) << top); count -= std::int64_t(1) << top) launch_graph(top);
        for (int rung = top - 1; rung >= 0; --rung)
            if ((count >> rung) & 1) launch_graph(rung);
        launch(stream_, false, gather_step_checks<Real>, dim3(1), dim3(1), checks_.get(), clock_.get(), first_bad_.get(),
               pressure_->solve_states());
        CUDA_CHECK(cudaStreamSynchronize(stream_));
        host_clock_ = checks_.get()->clock;
        steps_ = std::int64_t(host_clock_.steps);
        pressure_->read_stats(checks_.get()->solves, n_, stats_);
        throw_if_nonfinite();
    }

    // The graph of 2^rung steps, captured on its first use.
    void launch_graph(int rung) {
        cudaGraphExec_t& graph = step_graphs_[std::size_t(rung)];
        if (!graph) graph = capture_steps(1 << rung);
        CUDA_CHECK(cudaGraphLaunch(graph, stream_));
    }

    void clear_nonfinite_flags() {
        const unsigned long long none[3] = {kNoneBad, kNoneBad, kNoneBad};
        CUDA_CHECK(cudaMemcpy(first_bad_.get(), none, sizeof(none), cudaMemcpyHostToDevice));
    }

    void throw_if_nonfinite() {
        const unsigned long long* bad = checks_.get()->first_bad;
        int q = -1;
        for (int k = 0; k < 3; ++k)  // earliest step first; at one step density, velocity, position
            if (bad[k] != kNoneBad && (q < 0 || (bad[k] >> 32) < (bad[q] >> 32))) q = k;
        if (q < 0) return;
        clear_nonfinite_flags();
        const std::uint32_t id = std::uint32_t(bad[q] & 0xffffffffu);
        double values[3] = {0, 0, 0};
        if (q == 0) {
            std::vector<Real> rho(n_), prs(n_);
            read(Field::Densities, rho.data());
            read(Field::Pressures, prs.data());
            values[0] = double(rho[id]);
            values[1] = double(prs[id]);
        } else {
            std::vector<Real> state(n_ * 3);
            read(q == 1 ? Field::Velocities : Field::Positions, state.data());
            for (int k = 0; k < 3; ++k) values[k] = double(state[std::size_t(id) * 3 + k]);
        }
        const std::string detail = "now " + nonfinite_values(q, values) + ", at step " + std::to_string(steps_);
        throw NonFiniteError(std::int64_t(bad[q] >> 32), id, kNonFiniteQuantities[q], detail);
    }

    // The sort of the binned particles (ids ascend within a key), with the values the pressure
    // solver carries, then the density pass (at load, start = false: the clock stays).
    void enqueue_sort_and_density(const StepView<Real>& s, bool start) {
        enqueue_moving_obstacle_poses(s);
        sort_->enqueue(s.x, s.v, s.sx, s.sv, pressure_->carried(), s.n, s.stream, s.programmatic);
        enqueue_density(s, start);
    }

    // The passes of one step (step_passes.hpp says their order, for both backends), enqueued into
    // the graph being captured; the force pass also bins the particles for the next sort.
    struct EnqueuedStep {
        CudaSolver& solver;
        const StepView<Real> s;
        void sort_and_density() { solver.enqueue_sort_and_density(s, true); }
        void pressure_solver_after_density() { solver.pressure_->after_density(s); }
        bool has_normals() const { return solver.normals_; }
        void surface_normals() { enqueue_normals(s); }
        void forces() { enqueue_forces(s); }
        void pressure_solver_after_forces() { solver.pressure_->after_forces(s); }
        bool has_foam() const { return bool(solver.foam_); }
        void foam() { solver.foam_->enqueue(s); }
    };
    void enqueue_step() {
        EnqueuedStep step{*this, view()};
        run_step_passes(step);
    }

    cudaGraphExec_t capture_steps(int steps) {
        cudaGraph_t graph = nullptr;
        CUDA_CHECK(cudaStreamBeginCapture(stream_, cudaStreamCaptureModeThreadLocal));
        try {
            for (int s = 0; s < steps; ++s) enqueue_step();
        } catch (...) {
            cudaStreamEndCapture(stream_, &graph);
            if (graph) cudaGraphDestroy(graph);
            throw;
        }
        CUDA_CHECK(cudaStreamEndCapture(stream_, &graph));
        cudaGraphExec_t exec = nullptr;
        const cudaError_t e = cudaGraphInstantiate(&exec, graph, 0);
        cudaGraphDestroy(graph);
        check_cuda(e, "cudaGraphInstantiate");
        return exec;
    }

    void drop_graphs() {
        for (cudaGraphExec_t& g : step_graphs_)
            if (g) { cudaGraphExecDestroy(g); g = nullptr; }
    }

    // SPHCORE_THREADS_PER_PARTICLE (for benchmarks and tests): 1, kSumLanes or kWarp forces that layout;
    // unset, 0. (SPHCORE_SORT: ParticleSort.)
    static unsigned threads_per_particle_setting() {
        const char* v = std::getenv("SPHCORE_THREADS_PER_PARTICLE");
        if (!v || !*v) return 0;
        const std::string s(v);
        for (const unsigned threads : {1u, kSumLanes, kWarp})
            if (s == std::to_string(threads)) return threads;
        throw std::invalid_argument("SPHCORE_THREADS_PER_PARTICLE must be 1, " + std::to_string(kSumLanes) +
                                    " (this build's sum lanes) or " + std::to_string(kWarp) + " (a warp), got '" + s + "'");
    }

    SimParams<Real> p_;
    double dt_;
    int sm_count_ = 1, sm_threads_ = 2048;
    unsigned threads_per_particle_ = 0;  // 0: by the scene's size
    bool wide_ = true;                   // kSumLanes threads a particle, else 1
    bool warp_ = false;                  // the density and force kernels a warp a particle (and wide_)
    std::size_t n_ = 0;
    std::int64_t steps_ = 0;
    Stream stream_;
    std::array<cudaGraphExec_t, kGraphRungs> step_graphs_{};  // of 2^k steps (launch_graph)
    std::map<unsigned, cudaGraphicsResource*> gl_buffers_;  // write_positions_to_gl_buffer's, by GL name
    FluidMemory<Real> fluid_;
    std::unique_ptr<ParticleSort<Real>> sort_;
    BoundaryMemory<Real> boundary_;  // the obstacles' boundary particles (empty without)
    ObstacleMemory<Real> obstacles_;  // their geometry, which p_.obstacles views (empty without)
    BoundaryParticles<Real> host_boundary_;     // host copies, for obstacle_loads
    mutable ObstacleSet<Real> host_obstacles_;  // (its poses and frames: copied back when asked)
    std::size_t n_obstacles_ = 0;
    std::unique_ptr<CudaPressureSolver<Real>> pressure_;
    std::unique_ptr<Foam<Real>> foam_;  // null without foam
    // device clock (steps taken) and, by quantity, the first (step << 32 | id) gone non-finite
    static constexpr unsigned long long kNoneBad = ~0ull;
    DeviceBuffer<DeviceClock<Real>> clock_;
    DeviceBuffer<unsigned long long> first_bad_;
    PinnedHostValue<StepChecks<Real>> checks_;  // read back after each run of steps (launch_steps)
    DeviceClock<Real> host_clock_{};  // as last read back (or written)
    std::int64_t check_every_;
    bool adaptive_;
    unsigned effects_;  // the scene's mask (effects.hpp)
    bool normals_;      // a normal pass: surface tension or foam
    std::int64_t clock_steps_ = 0;  // the clock: time = clock_time_ + (steps_ - clock_steps_) dt
    double clock_time_ = 0.0;
    PressureSolveStats stats_;
};

}  // namespace
}  // namespace gpu

bool cuda_usable(std::string& why) {
    int count = 0;
    cudaError_t e = cudaGetDeviceCount(&count);
    if (e == cudaErrorNoDevice || (e == cudaSuccess && count == 0)) {
        cudaGetLastError();
        why = "no GPU: no CUDA device is present";
        return false;
    }
    if (e != cudaSuccess) {
        cudaGetLastError();
        why = std::string("no GPU: the CUDA driver is missing or unusable (") + cudaGetErrorString(e) + ")";
        return false;
    }
    cudaFuncAttributes attr;
    e = cudaFuncGetAttributes(&attr, gpu::probe_kernel);
    if (e != cudaSuccess) {
        cudaGetLastError();
        cudaDeviceProp prop{};
        cudaGetDeviceProperties(&prop, 0);
        why = std::string("the GPU (") + prop.name + ", sm_" + std::to_string(prop.major * 10 + prop.minor) +
              ") has no kernels in this build (compiled for sm_" SPHCORE_CUDA_ARCHS "): " + cudaGetErrorString(e);
        return false;
    }
    why = "";
    return true;
}

std::string cuda_build_description() {
    return "compiled for sm_" SPHCORE_CUDA_ARCHS " with nvcc " SPHCORE_NVCC_VERSION;
}

std::string cuda_device_name() {
    std::string why;
    if (!cuda_usable(why)) return "";
    int dev = 0;
    cudaDeviceProp prop{};
    if (cudaGetDevice(&dev) != cudaSuccess || cudaGetDeviceProperties(&prop, dev) != cudaSuccess) return "";
    return prop.name;
}

std::unique_ptr<Solver> make_cuda_solver(const SceneConfig& scene, Precision precision, const void* positions,
                                         const void* velocities, std::size_t n) {
    return make_for_precision<gpu::CudaSolver>(scene, precision, positions, velocities, n);
}

}  // namespace sphcore
