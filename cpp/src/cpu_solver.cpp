// CPU backend: the host solver. State in particle-id order; each step a stable sort by grid column
// (grid.hpp; the same order as the GPU's), a gather into that order, then the passes of
// step_passes.hpp over the cells (cpu_fluid.hpp's lane blocks): density, the pressure solver's
// (cpu_pressure_solver.hpp), normals (surface tension, foam), forces and integration, foam.
// Physics: stages.hpp, effects.hpp, foam.hpp.
#include <Eigen/Core>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "cpu_fluid.hpp"
#include "cpu_foam.hpp"
#include "cpu_pressure_solver.hpp"
#include "sphcore/obstacle_loads.hpp"
#include "sphcore/solver.hpp"
#include "sphcore/step_passes.hpp"

namespace sphcore {
namespace {

template <class Real>
class CpuSolver final : public Solver {
    using Fluid = CpuFluid<Real>;
    using Column = typename Fluid::Column;
    using Partials = typename Fluid::Partials;
    using Maxima = typename Fluid::Maxima;
    static constexpr int kLanes = Fluid::kLanes;

public:
    CpuSolver(const SceneConfig& scene, const Real* positions, const Real* velocities, std::size_t n)
        : f_(scene),
          pressure_solver_(make_cpu_pressure_solver<Real>(scene.pressure_solver, f_)),
          foam_(has(scene.effects, kFoam) ? std::make_unique<CpuFoam<Real>>(scene, f_) : nullptr),
          adaptive_(scene.adaptive),
          normals_(needs_normals(scene.effects)),
          dt_(scene.time_step),
          n_obstacles_(scene.obstacles.size()) {
        load(positions, velocities, n);
    }

    void step(std::int64_t n) override {
        for (std::int64_t s = 0; s < n; ++s) {
            const Real dt = adaptive_ ? step_limit(f_.v2max, f_.a2max, f_.p.dt, f_.p, limiter_) : f_.p.dt;
            one_step(dt, adaptive_ ? clock_time_ + double(dt) : time_after(steps_ + 1));
        }
    }

    void advance(double duration) override {
        if (!adaptive_) {
            step(std::llround(duration / dt_));
            return;
        }
        const double t_end = time() + duration;
        while (time() < t_end) {
            Real dt = step_limit(f_.v2max, f_.a2max, f_.p.dt, f_.p, limiter_);
            const bool last = clamp_to_end(dt, limiter_, clock_time_, t_end);
            one_step(dt, last ? t_end : clock_time_ + double(dt));
            if (last) clock_time_ = t_end;
        }
    }

    double last_dt() const override { return double(f_.dt); }
    int last_limiter() const override { return limiter_; }

    void read(Field f, void* dst) const override {
        Real* out = static_cast<Real*>(dst);
        const std::size_t n = f_.order.size();
        if (f == Field::Positions || f == Field::Velocities) {
            const Column* c[3] = {&f_.x, &f_.y, &f_.z};
            if (f == Field::Velocities) { c[0] = &f_.vx; c[1] = &f_.vy; c[2] = &f_.vz; }
            for (std::size_t i = 0; i < n; ++i)
                for (int a = 0; a < 3; ++a) out[3 * i + a] = (*c[a])[Eigen::Index(i)];
            return;
        }
        if (f == Field::DensityWarmStart || f == Field::DivergenceWarmStart) {  // id order
            pressure_solver_->read_warm_start(f, out);
            return;
        }
        const Column& col = f == Field::Densities ? f_.rho : f_.prs;  // cell order
        for (std::size_t s = 0; s < n; ++s) out[f_.order[s]] = col[Eigen::Index(s)];
    }

    void set_warm_start(const void* kappa, const void* kappa_v) override {
        pressure_solver_->set_warm_start(static_cast<const Real*>(kappa), static_cast<const Real*>(kappa_v));
    }
    std::pair<double, double> step_maxima() const override { return {double(f_.v2max), double(f_.a2max)}; }
    void set_step_maxima(double v2max, double a2max) override {
        f_.v2max = Real(v2max);
        f_.a2max = Real(a2max);
        f_.dt = adaptive_ ? step_limit(f_.v2max, f_.a2max, f_.p.dt, f_.p, limiter_) : f_.p.dt;
    }

    void set_state(const void* positions, const void* velocities, std::size_t n) override {
        load(static_cast<const Real*>(positions), static_cast<const Real*>(velocities), n);
    }

    std::size_t n_particles() const override { return f_.order.size(); }
    Precision precision() const override { return sizeof(Real) == 4 ? Precision::Float32 : Precision::Float64; }
    std::string backend() const override { return "cpu"; }
    double time() const override { return adaptive_ ? clock_time_ : time_after(steps_); }
    // A fixed step's clock after `steps` steps (the CUDA backend's pose pass counts the same way).
    double time_after(std::int64_t steps) const { return clock_time_ + double(steps - clock_steps_) * dt_; }
    std::int64_t steps() const override { return steps_; }
    void set_clock(std::int64_t steps, double time) override {
        steps_ = clock_steps_ = steps;
        clock_time_ = time;
    }
    std::vector<std::pair<std::string, std::size_t>> memory() const override {
        const std::size_t n = f_.order.size();
        return {{"state", n * (15 + (normals_ ? 3 : 0) + (f_.p.solves_pressure ? 6 : 0) +
                                    pressure_solver_->values_per_particle()) * sizeof(Real)},
                {"sort", n * (sizeof(GridKey) + sizeof(std::uint32_t))},
                {"grid", f_.cells.bytes()},
                {"obstacles", f_.boundary.size() * 4 * sizeof(Real) + f_.boundary.cells.bytes() + f_.obstacles.bytes()},
                {"foam", foam_ ? foam_->memory_bytes() : 0}};
    }

    std::size_t n_diffuse() const override { return foam_ ? foam_->size() : 0; }
    void read_diffuse(void* dst) const override {
        if (foam_) foam_->read(static_cast<Real*>(dst));
    }
    void set_diffuse(const void* src, std::size_t n) override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        foam_->set(static_cast<const Real*>(src), n);
    }
    void read_foam_potentials(void* dst) const override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        foam_->read_potentials(static_cast<Real*>(dst));
    }
    std::pair<std::uint64_t, std::uint64_t> foam_counts() const override {
        return foam_ ? foam_->counts() : std::pair<std::uint64_t, std::uint64_t>{0, 0};
    }
    PressureSolveStats pressure_solve_stats() const override { return pressure_solver_->stats(); }
    std::vector<double> obstacle_loads() const override {
        if (!has(f_.effects, kObstacles)) return {};
        const FluidSnapshot<Real> fluid{f_.sx.data(), f_.sy.data(), f_.sz.data(), f_.svx.data(), f_.svy.data(),
                                        f_.svz.data(), f_.prs.data(), f_.inv_rho.data(), f_.order.size()};
        return sphcore::obstacle_loads(f_.effects, n_obstacles_, f_.p, f_.boundary, f_.p.obstacles, fluid);
    }

private:
    template <class Step>
    friend void sphcore::run_step_passes(Step&);

    // One step of dt, ending at the clock's time t_end (the moving obstacles' poses: at its start
    // and end, moving_obstacles.hpp).
    void one_step(Real dt, double t_end) {
        f_.dt = dt;
        for (int k = 0; k < f_.p.obstacles.moving_count; ++k) pose_pass(f_.p.obstacles, k, time(), t_end);
        run_step_passes(*this);
        ++steps_;
        if (adaptive_) clock_time_ += double(dt);
        throw_if_nonfinite();
    }

    // The passes of step_passes.hpp.
    void sort_and_density() {
        sort_by_cell();
        pressure_solver_->gather();
        density_and_pressure();
    }
    void pressure_solver_after_density() { pressure_solver_->after_density(); }
    bool has_normals() const { return normals_; }
    void pressure_solver_after_forces() { pressure_solver_->after_forces(); }
    bool has_foam() const { return bool(foam_); }
    void foam() { foam_->step(f_.dt, std::uint64_t(steps_) + 1); }

    void load(const Real* positions, const Real* velocities, std::size_t n) {
        const Eigen::Index m = Eigen::Index(n);
        for (Column* c : {&f_.x, &f_.y, &f_.z, &f_.vx, &f_.vy, &f_.vz, &f_.sx, &f_.sy, &f_.sz, &f_.svx, &f_.svy, &f_.svz, &f_.rho, &f_.inv_rho, &f_.prs})
            c->resize(m);
        for (Column* c : {&f_.snx, &f_.sny, &f_.snz}) c->resize(normals_ ? m : 0);
        for (Column* c : {&f_.pvx, &f_.pvy, &f_.pvz, &f_.pux, &f_.puy, &f_.puz}) c->resize(f_.p.solves_pressure ? m : 0);
        pressure_solver_->resize(n);
        if (foam_) foam_->resize(n);
        for (Eigen::Index i = 0; i < m; ++i) {
            f_.x[i] = positions[3 * i]; f_.y[i] = positions[3 * i + 1]; f_.z[i] = positions[3 * i + 2];
            f_.vx[i] = velocities[3 * i]; f_.vy[i] = velocities[3 * i + 1]; f_.vz[i] = velocities[3 * i + 2];
        }
        keys_.resize(n);
        f_.order.resize(n);
        initial_step_maxima(velocities, n, f_.p, f_.v2max, f_.a2max);
        f_.dt = adaptive_ ? step_limit(f_.v2max, f_.a2max, f_.p.dt, f_.p, limiter_) : f_.p.dt;
        // the state's densities and pressures, so that a fresh solver reports them before any step
        // (the moving obstacles where they are now)
        for (int k = 0; k < f_.p.obstacles.moving_count; ++k) pose_pass(f_.p.obstacles, k, time(), time());
        sort_and_density();
    }

    // Sort by (column, id): a stable counting sort by column from id order (cell_list.hpp), as the GPU's
    // sorts order them; then gather the state into that order.
    void sort_by_cell() {
        const std::int64_t n = std::int64_t(f_.order.size());
#pragma omp parallel for schedule(static)
        for (std::int64_t i = 0; i < n; ++i) keys_[std::size_t(i)] = sort_key(f_.x[i], f_.y[i], f_.z[i], f_.p);
        f_.cells.build(keys_.data(), std::size_t(n), f_.order.data());
#pragma omp parallel for schedule(static)
        for (std::int64_t s = 0; s < n; ++s) {
            const std::uint32_t id = f_.order[std::size_t(s)];
            f_.sx[s] = f_.x[id]; f_.sy[s] = f_.y[id]; f_.sz[s] = f_.z[id];
            f_.svx[s] = f_.vx[id]; f_.svy[s] = f_.vy[id]; f_.svz[s] = f_.vz[id];
        }
    }

    // The per-block loops live in member functions, not in the lambdas that for_each_lane_block
    // calls: GCC does not vectorise a SIMD loop written inside a lambda in an OpenMP region.
    // (Each pass is a template on the effects it reads: with_effects, effects.hpp.)
    void density_and_pressure() {
        with_effects<kObstacles | kMeshesOrMotion>(f_.effects, [this](auto effects) {
            using E = decltype(effects);
            f_.for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
                this->template density_block<E::value>(cx, cy, cz, first, last);
            });
        });
    }

    void surface_normals() {
        f_.for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
            normal_block(cx, cy, cz, first, last);
        });
    }

    // The forces, then each particle integrated, or (solves_pressure) its v* and u for the
    // pressure solver, whose last pass integrates and takes the maxima.
    void forces() {
        f_.clear_maxima();
        with_effects<kAllEffects>(f_.effects, [this](auto effects) {
            using E = decltype(effects);
            f_.for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
                this->template force_block<E::value>(cx, cy, cz, first, last, f_.thread_maxima());
            });
        });
        if (!f_.p.solves_pressure) f_.reduce_maxima();
    }

    // Density and pressure of the particles first..last of cell (cx, cy, cz).
    template <unsigned Effects>
    void density_block(int cx, int cy, int cz, unsigned first, unsigned last) {
        const Real *X = f_.sx.data(), *Y = f_.sy.data(), *Z = f_.sz.data();
        const SimParams<Real> p = f_.p;
        Real xi[kLanes], yi[kLanes], zi[kLanes], w[kSumLanes][kLanes];
        for (int k = 0; k < kLanes; ++k) {  // lanes past `last` repeat it; their sums are dropped
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = X[i]; yi[k] = Y[i]; zi[k] = Z[i];
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, f_.cells.view());
        const NeighbourRows boundary_rows = f_.template boundary_rows_of<Effects>(cx, cy, cz);
        const Real *BX = f_.boundary.x.data(), *BY = f_.boundary.y.data(), *BZ = f_.boundary.z.data();
        const Real* BPSI = f_.boundary.psi_over_m.data();
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real wq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_density(wq[k], norm2(xi[k] - xj, yi[k] - yj, zi[k] - zj), p);
                }
            // the boundary particles after the fluid, in the same partials (as the GPU's)
            if constexpr (has(Effects, kObstacles))
            for (int r = 0; r < boundary_rows.count; ++r)
                for (unsigned j = boundary_rows.begin[r]; j < boundary_rows.partial_end(r, q); ++j) {
                    const Real xj = BX[j], yj = BY[j], zj = BZ[j], psi_j = BPSI[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_boundary_density(wq[k], norm2(xi[k] - xj, yi[k] - yj, zi[k] - zj), psi_j, p);
                }
            std::copy(wq, wq + kLanes, w[q]);
        }
        Fluid::fold_partials(w);
        for (unsigned i = first; i <= last; ++i) {
            const Vec3<Real> x{X[i], Y[i], Z[i]};
            Real w_sum = w[0][i - first];
            if constexpr (has(Effects, kMeshesOrMotion)) w_sum = add_moving_density(w_sum, x, p);
            const Real rho = density_of(w_sum, x, p);
            f_.rho[i] = rho;
            f_.inv_rho[i] = Real(1) / rho;
            f_.prs[i] = pressure_of(rho, p);
        }
    }

    // Surface normals (effects.hpp) of the particles first..last of cell (cx, cy, cz).
    void normal_block(int cx, int cy, int cz, unsigned first, unsigned last) {
        const Real *X = f_.sx.data(), *Y = f_.sy.data(), *Z = f_.sz.data(), *INV = f_.inv_rho.data();
        const SimParams<Real> p = f_.p;
        Real xi[kLanes], yi[kLanes], zi[kLanes], nx[kSumLanes][kLanes], ny[kSumLanes][kLanes], nz[kSumLanes][kLanes];
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = X[i]; yi[k] = Y[i]; zi[k] = Z[i];
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, f_.cells.view());
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real nxq[kLanes] = {}, nyq[kLanes] = {}, nzq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j], inv_rho_j = INV[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_normal(nxq[k], nyq[k], nzq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, inv_rho_j, p);
                }
            Fluid::store_partial3(q, nxq, nyq, nzq, nx, ny, nz);
        }
        for (Partials* s : {&nx, &ny, &nz}) Fluid::fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            f_.snx[i] = nx[0][i - first];
            f_.sny[i] = ny[0][i - first];
            f_.snz[i] = nz[0][i - first];
        }
    }

    // Forces on the particles first..last of cell (cx, cy, cz), then their integration.
    template <unsigned Effects>
    void force_block(int cx, int cy, int cz, unsigned first, unsigned last, Maxima& maxima) {
        constexpr bool kNormals = has(Effects, kSurfaceTension);
        const Real *X = f_.sx.data(), *Y = f_.sy.data(), *Z = f_.sz.data();
        const Real *VX = f_.svx.data(), *VY = f_.svy.data(), *VZ = f_.svz.data();
        const Real *INV = f_.inv_rho.data(), *P = f_.prs.data();
        const Real *NX = f_.snx.data(), *NY = f_.sny.data(), *NZ = f_.snz.data();  // empty without surface tension
        const SimParams<Real> p = f_.p;
        Real xi[kLanes], yi[kLanes], zi[kLanes], vxi[kLanes], vyi[kLanes], vzi[kLanes], pi[kLanes], inv_rho_i[kLanes];
        Real nxi[kLanes] = {}, nyi[kLanes] = {}, nzi[kLanes] = {};
        // partial sums: force density f, and XSPH's velocity correction u (effects.hpp)
        Real fx[kSumLanes][kLanes], fy[kSumLanes][kLanes], fz[kSumLanes][kLanes];
        Real ux[kSumLanes][kLanes], uy[kSumLanes][kLanes], uz[kSumLanes][kLanes];
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = X[i]; yi[k] = Y[i]; zi[k] = Z[i];
            vxi[k] = VX[i]; vyi[k] = VY[i]; vzi[k] = VZ[i];
            pi[k] = P[i];
            inv_rho_i[k] = INV[i];
            if constexpr (kNormals) { nxi[k] = NX[i]; nyi[k] = NY[i]; nzi[k] = NZ[i]; }
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, f_.cells.view());
        const NeighbourRows boundary_rows = f_.template boundary_rows_of<Effects>(cx, cy, cz);
        const Real *BX = f_.boundary.x.data(), *BY = f_.boundary.y.data(), *BZ = f_.boundary.z.data();
        const Real* BPSI = f_.boundary.psi_over_m.data();
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real fxq[kLanes] = {}, fyq[kLanes] = {}, fzq[kLanes] = {}, uxq[kLanes] = {}, uyq[kLanes] = {}, uzq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j], vxj = VX[j], vyj = VY[j], vzj = VZ[j];
                    const Real pj = P[j], inv_rho_j = INV[j];
                    const Real nxj = kNormals ? NX[j] : Real(0), nyj = kNormals ? NY[j] : Real(0),
                               nzj = kNormals ? NZ[j] : Real(0);
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k) {
                        accumulate_force<Effects>(fxq[k], fyq[k], fzq[k], uxq[k], uyq[k], uzq[k], xi[k] - xj, yi[k] - yj,
                                                  zi[k] - zj, vxj - vxi[k], vyj - vyi[k], vzj - vzi[k], nxi[k] - nxj,
                                                  nyi[k] - nyj, nzi[k] - nzj, pi[k], pj, inv_rho_i[k], inv_rho_j, p);
                    }
                }
            if constexpr (has(Effects, kObstacles))
            for (int r = 0; r < boundary_rows.count; ++r)
                for (unsigned j = boundary_rows.begin[r]; j < boundary_rows.partial_end(r, q); ++j) {
                    const Real xj = BX[j], yj = BY[j], zj = BZ[j], psi_j = BPSI[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_boundary_force<Effects>(fxq[k], fyq[k], fzq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj,
                                                           vxi[k], vyi[k], vzi[k], psi_j, std::max(pi[k], Real(0)),
                                                           inv_rho_i[k], p);
                }
            Fluid::store_partial3(q, fxq, fyq, fzq, fx, fy, fz);
            if constexpr (has(Effects, kXsph)) Fluid::store_partial3(q, uxq, uyq, uzq, ux, uy, uz);
        }
        for (Partials* s : {&fx, &fy, &fz}) Fluid::fold_partials(*s);
        if constexpr (has(Effects, kXsph))
            for (Partials* s : {&ux, &uy, &uz}) Fluid::fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            Vec3<Real> x{X[i], Y[i], Z[i]}, v{VX[i], VY[i], VZ[i]};
            Vec3<Real> f{fx[0][k], fy[0][k], fz[0][k]};
            if constexpr (has(Effects, kMeshesOrMotion)) {
                const Vec3<Real> m = moving_force<Effects>(x, v, P[i], INV[i], p);
                f = {f.x + m.x, f.y + m.y, f.z + m.z};
            }
            const Vec3<Real> a = acceleration<Effects>(f, x, P[i], INV[i], p);
            const Vec3<Real> u = has(Effects, kXsph) ? Vec3<Real>{ux[0][k], uy[0][k], uz[0][k]} : Vec3<Real>{0, 0, 0};
            if (p.solves_pressure) {  // the velocity without pressure, for the solver; its drift moves
                const Vec3<Real> w = kick(v, a, f_.dt);
                f_.pvx[i] = w.x; f_.pvy[i] = w.y; f_.pvz[i] = w.z;
                f_.pux[i] = u.x; f_.puy[i] = u.y; f_.puz[i] = u.z;
                maxima.a2 = std::max(maxima.a2, norm2(a.x, a.y, a.z));  // without pressure (dfsph.hpp)
                continue;
            }
            integrate<Effects>(x, v, a, u, f_.dt, p);
            f_.finish_particle(i, x, v, a, maxima);
        }
    }

    // The first particle (lowest id) of this step whose density, velocity or position went
    // non-finite, by quantity; raised as NonFiniteError.
    void throw_if_nonfinite() {
        for (int q = 0; q < 3; ++q) {
            if (f_.first_bad[q] == Fluid::kNone) continue;
            const std::uint32_t id = f_.first_bad[q];
            f_.first_bad[0] = f_.first_bad[1] = f_.first_bad[2] = Fluid::kNone;
            double values[3] = {0, 0, 0};
            if (q == 0) {
                for (std::size_t s = 0; s < f_.order.size(); ++s)
                    if (f_.order[s] == id) {
                        values[0] = double(f_.rho[Eigen::Index(s)]);
                        values[1] = double(f_.prs[Eigen::Index(s)]);
                    }
            } else {
                const Column* c[3] = {q == 1 ? &f_.vx : &f_.x, q == 1 ? &f_.vy : &f_.y, q == 1 ? &f_.vz : &f_.z};
                for (int k = 0; k < 3; ++k) values[k] = double((*c[k])[id]);
            }
            throw NonFiniteError(steps_, id, kNonFiniteQuantities[q], nonfinite_values(q, values));
        }
    }

    // the fluid (the passes' shared state), then the pressure solver and the foam working on it
    Fluid f_;
    std::unique_ptr<CpuPressureSolver<Real>> pressure_solver_;
    std::unique_ptr<CpuFoam<Real>> foam_;  // the scene's foam (null without): its pass after each step
    bool adaptive_;
    bool normals_;  // a normal pass: surface tension or foam
    int limiter_ = kLimitMax;
    double dt_;  // the scene's step in double, for the clock
    std::size_t n_obstacles_;
    std::int64_t clock_steps_ = 0;  // the clock: time = clock_time_ + (steps_ - clock_steps_) dt
    double clock_time_ = 0.0;
    std::vector<GridKey> keys_;  // by id: this step's sort keys
    std::int64_t steps_ = 0;
};

}  // namespace

std::unique_ptr<Solver> make_cpu_solver(const SceneConfig& scene, Precision precision, const void* positions,
                                        const void* velocities, std::size_t n) {
    return make_for_precision<CpuSolver>(scene, precision, positions, velocities, n);
}

}  // namespace sphcore
