// CPU backend. State in particle-id order (Eigen columns); each step a stable sort by grid column
// (grid.hpp; the same order as the GPU's), a gather into that order, and two passes over the
// cells (three with surface tension or foam: the normals between them), then foam's pass if any. Each pass takes a cell's particles kLanes at a time and vectorises across them (OpenMP
// SIMD), visiting neighbours j one by one and summing them in grid.hpp's kSumLanes partial sums (by row):
// every particle's sum runs in the same order as the CUDA backend's, so the two agree bit for bit.
// Physics: stages.hpp (DFSPH's solves: dfsph.hpp, three more passes a step and two an iteration).
#include <Eigen/Core>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "sphcore/boundary.hpp"
#include "sphcore/dfsph.hpp"
#include "sphcore/foam.hpp"
#include "sphcore/grid.hpp"
#include "sphcore/solver.hpp"
#include "sphcore/stages.hpp"

namespace sphcore {
namespace {

template <class Real>
class CpuSolver final : public Solver {
    using Column = Eigen::Array<Real, Eigen::Dynamic, 1>;
    // particles of one cell processed together: one 256-bit register of Real
    static constexpr int kLanes = 32 / sizeof(Real);
    // largest squared speed and acceleration seen by one thread, padded to its own cache line
    struct alignas(64) Maxima {
        Real v2 = 0, a2 = 0;
    };
    // one thread's share of a DFSPH solve's error sum (dfsph.hpp: fixed point), likewise padded
    struct alignas(64) ErrorSum {
        std::uint64_t units = 0;
    };

public:
    CpuSolver(const SceneConfig& scene, const Real* positions, const Real* velocities, std::size_t n)
        : adaptive_(scene.adaptive),
          effects_(scene.effects),
          foam_(has(scene.effects, kFoam)),
          normals_(needs_normals(scene.effects)),
          p_(make_params<Real>(scene)),
          fp_(make_foam_params<Real>(scene)),
          dt_(scene.time_step),
          cell_start_(std::size_t(make_grid_shape(scene).columns()) + 1) {
        if (has(effects_, kObstacles)) boundary_ = make_boundary<Real>(scene, p_);
        load(positions, velocities, n);
    }

    void step(std::int64_t n) override {
        for (std::int64_t s = 0; s < n; ++s) one_step(adaptive_ ? step_limit(v2max_, a2max_, p_.dt, p_, limiter_) : p_.dt);
    }

    void advance(double duration) override {
        if (!adaptive_) {
            step(std::llround(duration / dt_));
            return;
        }
        const double t_end = time() + duration;
        while (time() < t_end) {
            Real dt = step_limit(v2max_, a2max_, p_.dt, p_, limiter_);
            const bool last = clamp_to_end(dt, limiter_, clock_time_, t_end);
            one_step(dt);
            if (last) clock_time_ = t_end;
        }
    }

    double last_dt() const override { return double(dt_now_); }
    int last_limiter() const override { return limiter_; }

    void read(Field f, void* dst) const override {
        Real* out = static_cast<Real*>(dst);
        const std::size_t n = order_.size();
        if (f == Field::Positions || f == Field::Velocities) {
            const Column* c[3] = {&x_, &y_, &z_};
            if (f == Field::Velocities) { c[0] = &vx_; c[1] = &vy_; c[2] = &vz_; }
            for (std::size_t i = 0; i < n; ++i)
                for (int a = 0; a < 3; ++a) out[3 * i + a] = (*c[a])[Eigen::Index(i)];
            return;
        }
        if (f == Field::DensityWarmStart || f == Field::DivergenceWarmStart) {  // id order
            if (!p_.dfsph) throw std::invalid_argument(kNoDfsph);
            const Column& col = f == Field::DensityWarmStart ? kappa_id_ : kappa_v_id_;
            for (std::size_t i = 0; i < n; ++i) out[i] = col[Eigen::Index(i)];
            return;
        }
        const Column& col = f == Field::Densities ? rho_ : prs_;  // cell order
        for (std::size_t s = 0; s < n; ++s) out[order_[s]] = col[Eigen::Index(s)];
    }

    void set_warm_start(const void* kappa, const void* kappa_v) override {
        if (!p_.dfsph) throw std::invalid_argument(kNoDfsph);
        const Real* a = static_cast<const Real*>(kappa);
        const Real* b = static_cast<const Real*>(kappa_v);
        for (Eigen::Index i = 0; i < kappa_id_.size(); ++i) { kappa_id_[i] = a[i]; kappa_v_id_[i] = b[i]; }
    }
    std::pair<double, double> step_maxima() const override { return {double(v2max_), double(a2max_)}; }
    void set_step_maxima(double v2max, double a2max) override {
        v2max_ = Real(v2max);
        a2max_ = Real(a2max);
        dt_now_ = adaptive_ ? step_limit(v2max_, a2max_, p_.dt, p_, limiter_) : p_.dt;
    }

    void set_state(const void* positions, const void* velocities, std::size_t n) override {
        load(static_cast<const Real*>(positions), static_cast<const Real*>(velocities), n);
    }

    std::size_t n_particles() const override { return order_.size(); }
    Precision precision() const override { return sizeof(Real) == 4 ? Precision::Float32 : Precision::Float64; }
    std::string backend() const override { return "cpu"; }
    double time() const override {
        return adaptive_ ? clock_time_ : clock_time_ + double(steps_ - clock_steps_) * dt_;
    }
    std::int64_t steps() const override { return steps_; }
    void set_clock(std::int64_t steps, double time) override {
        steps_ = clock_steps_ = steps;
        clock_time_ = time;
    }
    std::vector<std::pair<std::string, std::size_t>> memory() const override {
        const std::size_t n = order_.size();
        return {{"state", n * (15 + (normals_ ? 3 : 0) + (p_.dfsph ? 15 : 0)) * sizeof(Real)},
                {"sort", n * 2 * sizeof(unsigned) + fill_.size() * sizeof(unsigned)},
                {"grid", cell_start_.size() * sizeof(unsigned)},
                {"obstacles", boundary_.size() * 4 * sizeof(Real) + boundary_.cell_start.size() * sizeof(unsigned)},
                {"foam", diffuse_.capacity() * sizeof(DiffuseParticle<Real>) + potentials_.size() * sizeof(FoamPotentials<Real>) +
                             std::size_t(unx_.size()) * 3 * sizeof(Real) +
                             (counts_.size() + slot_.size()) * sizeof(unsigned) + alive_.size()}};
    }

    std::size_t n_diffuse() const override { return diffuse_.size(); }
    void read_diffuse(void* dst) const override {
        Real* out = static_cast<Real*>(dst);
        for (const DiffuseParticle<Real>& d : diffuse_) {
            const Real values[kDiffuseValues] = {d.x.x, d.x.y, d.x.z, d.lifetime, d.v.x, d.v.y, d.v.z, d.kind};
            out = std::copy(values, values + kDiffuseValues, out);
        }
    }
    void set_diffuse(const void* src, std::size_t n) override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        if (n > fp_.capacity)
            throw std::invalid_argument("foam: " + std::to_string(n) + " diffuse particles given, the capacity is " +
                                        std::to_string(fp_.capacity));
        const Real* in = static_cast<const Real*>(src);
        diffuse_.resize(n);
        for (std::size_t k = 0; k < n; ++k, in += kDiffuseValues)
            diffuse_[k] = {{in[0], in[1], in[2]}, in[3], {in[4], in[5], in[6]}, in[7]};
    }
    void read_foam_potentials(void* dst) const override {
        if (!foam_) throw std::invalid_argument(kNoFoam);
        Real* out = static_cast<Real*>(dst);
        for (const FoamPotentials<Real>& u : potentials_) {
            const Real values[kPotentialValues] = {u.trapped_air, u.wave_crest, u.kinetic_energy, Real(u.neighbours)};
            out = std::copy(values, values + kPotentialValues, out);
        }
    }
    std::pair<std::uint64_t, std::uint64_t> foam_counts() const override { return {emitted_, dropped_}; }
    PressureSolveStats pressure_solve_stats() const override { return stats_; }

private:
    void one_step(Real dt) {
        dt_now_ = dt;
        sort_by_cell();
        density_and_pressure();
        if (p_.dfsph) {
            dfsph_factors();
            stats_.divergence_iterations = 0;
            stats_.divergence_error = 0.0;
            if (p_.dfsph_divergence_free) dfsph_solve(DfsphSolve::Divergence, svx_, svy_, svz_, kappa_v_);
        }
        if (normals_) surface_normals();
        forces_and_integrate();  // with DFSPH: v* = v + dt a_nonpressure, into wvx_, ...
        if (p_.dfsph) {
            dfsph_solve(DfsphSolve::Density, wvx_, wvy_, wvz_, kappa_);
            dfsph_drift();
        }
        if (foam_) foam_step(dt, std::uint64_t(steps_) + 1);
        ++steps_;
        if (adaptive_) clock_time_ += double(dt);
        throw_if_nonfinite();
    }

    void load(const Real* positions, const Real* velocities, std::size_t n) {
        const Eigen::Index m = Eigen::Index(n);
        for (Column* c : {&x_, &y_, &z_, &vx_, &vy_, &vz_, &sx_, &sy_, &sz_, &svx_, &svy_, &svz_, &rho_, &inv_rho_, &prs_})
            c->resize(m);
        for (Column* c : {&snx_, &sny_, &snz_}) c->resize(normals_ ? m : 0);
        for (Column* c : {&alpha_, &gsx_, &gsy_, &gsz_, &k_, &kappa_, &kappa_v_, &kappa_id_, &kappa_v_id_, &wvx_, &wvy_,
                          &wvz_, &wux_, &wuy_, &wuz_})
            c->resize(p_.dfsph ? m : 0);
        // a new state starts without pressure to warm-start from
        kappa_id_.setZero();
        kappa_v_id_.setZero();
        for (Column* c : {&unx_, &uny_, &unz_}) c->resize(foam_ ? m : 0);
        if (foam_) {
            potentials_.assign(n, FoamPotentials<Real>{});
            counts_.assign(n, 0u);
            slot_.resize(n);
        }
        for (Eigen::Index i = 0; i < m; ++i) {
            x_[i] = positions[3 * i]; y_[i] = positions[3 * i + 1]; z_[i] = positions[3 * i + 2];
            vx_[i] = velocities[3 * i]; vy_[i] = velocities[3 * i + 1]; vz_[i] = velocities[3 * i + 2];
        }
        keys_.resize(n);
        order_.resize(n);
        initial_step_maxima(velocities, n, p_, v2max_, a2max_);
        dt_now_ = adaptive_ ? step_limit(v2max_, a2max_, p_.dt, p_, limiter_) : p_.dt;
        // the state's densities and pressures, so that a fresh solver reports them before any step
        sort_by_cell();
        density_and_pressure();
    }

    // Sort by (column, id): a stable counting sort by column from id order, as the GPU's radix
    // sort orders them; then gather the state into that order.
    void sort_by_cell() {
        const std::int64_t n = std::int64_t(order_.size());
#pragma omp parallel for schedule(static)
        for (std::int64_t i = 0; i < n; ++i) keys_[std::size_t(i)] = sort_key(x_[i], y_[i], z_[i], p_);
        std::fill(cell_start_.begin(), cell_start_.end(), 0u);
        for (std::int64_t i = 0; i < n; ++i) ++cell_start_[keys_[std::size_t(i)] + 1];
        for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
        fill_ = cell_start_;
        for (std::int64_t i = 0; i < n; ++i) order_[fill_[keys_[std::size_t(i)]]++] = std::uint32_t(i);
#pragma omp parallel for schedule(static)
        for (std::int64_t s = 0; s < n; ++s) {
            const std::uint32_t id = order_[std::size_t(s)];
            sx_[s] = x_[id]; sy_[s] = y_[id]; sz_[s] = z_[id];
            svx_[s] = vx_[id]; svy_[s] = vy_[id]; svz_[s] = vz_[id];
            if (p_.dfsph) { kappa_[s] = kappa_id_[id]; kappa_v_[s] = kappa_v_id_[id]; }
        }
    }

    // Calls block(cx, cy, cz, first, last) for each run of at most kLanes particles of a cell.
    template <class Block>
    void for_each_lane_block(Block&& block) const {
        const std::int64_t cells = std::int64_t(p_.nx) * p_.ny * p_.nz;
        const unsigned* start = cell_start_.data();
        const int nx = p_.nx, ny = p_.ny;
#pragma omp parallel for schedule(dynamic, 64)
        for (std::int64_t c = 0; c < cells; ++c) {
            const int cx = int(c % nx), cy = int((c / nx) % ny), cz = int(c / (std::int64_t(nx) * ny));
            const unsigned column = row_base(cy, cz, p_) + unsigned(cx * kSubCells);
            const unsigned s = start[column], e = start[column + kSubCells];
            if (s == e) continue;
            for (unsigned first = s; first < e; first += kLanes)
                block(cx, cy, cz, first, std::min(e, first + kLanes) - 1);
        }
    }

    // The per-block loops live in member functions, not in the lambdas that for_each_lane_block
    // calls: GCC does not vectorise a SIMD loop written inside a lambda in an OpenMP region.
    // (Each pass is a template on the effects it reads: with_effects, effects.hpp.)
    void density_and_pressure() {
        with_effects<kObstacles>(effects_, [this](auto effects) {
            using E = decltype(effects);
            for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
                this->template density_block<E::value>(cx, cy, cz, first, last);
            });
        });
    }

    void surface_normals() {
        for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
            normal_block(cx, cy, cz, first, last);
        });
    }

    void forces_and_integrate() {
        std::fill(thread_max_.begin(), thread_max_.end(), Maxima{});
        with_effects<kAllEffects>(effects_, [this](auto effects) {
            using E = decltype(effects);
            for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
                this->template force_block<E::value>(cx, cy, cz, first, last, thread_max_[std::size_t(omp_get_thread_num())]);
            });
        });
        if (!p_.dfsph) reduce_maxima();
    }

    // The boundary particles' rows around cell (cx, cy, cz): none without obstacles.
    template <unsigned Effects>
    NeighbourRows boundary_rows_of(int cx, int cy, int cz) const {
        if constexpr (has(Effects, kObstacles)) return neighbour_rows(cx, cy, cz, p_, boundary_.cell_start.data());
        return NeighbourRows{};
    }

    // s[q][k], partial q of lane k's sum, combined in grid.hpp's order: the sums end in s[0].
    using Partials = Real[kSumLanes][kLanes];

    // Partial q of a vector sum (its three components' lanes) kept for the fold.
    static void store_partial3(unsigned q, const Real (&x)[kLanes], const Real (&y)[kLanes], const Real (&z)[kLanes],
                               Partials& px, Partials& py, Partials& pz) {
        std::copy(x, x + kLanes, px[q]);
        std::copy(y, y + kLanes, py[q]);
        std::copy(z, z + kLanes, pz[q]);
    }

    static void fold_partials(Real (&s)[kSumLanes][kLanes]) {
        for_each_fold([&](unsigned o) {
            for (unsigned q = 0; q < o; ++q)
#pragma omp simd
                for (int k = 0; k < kLanes; ++k) s[q][k] = s[q][k] + s[q + o][k];
        });
    }

    // Density and pressure of the particles first..last of cell (cx, cy, cz).
    template <unsigned Effects>
    void density_block(int cx, int cy, int cz, unsigned first, unsigned last) {
        const Real *X = sx_.data(), *Y = sy_.data(), *Z = sz_.data();
        const SimParams<Real> p = p_;
        Real xi[kLanes], yi[kLanes], zi[kLanes], w[kSumLanes][kLanes];
        for (int k = 0; k < kLanes; ++k) {  // lanes past `last` repeat it; their sums are dropped
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = X[i]; yi[k] = Y[i]; zi[k] = Z[i];
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, cell_start_.data());
        const NeighbourRows boundary_rows = boundary_rows_of<Effects>(cx, cy, cz);
        const Real *BX = boundary_.x.data(), *BY = boundary_.y.data(), *BZ = boundary_.z.data();
        const Real* BPSI = boundary_.psi_over_m.data();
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
        fold_partials(w);
        for (unsigned i = first; i <= last; ++i) {
            const Real rho = density_of(w[0][i - first], Vec3<Real>{X[i], Y[i], Z[i]}, p);
            rho_[i] = rho;
            inv_rho_[i] = Real(1) / rho;
            prs_[i] = pressure_of(rho, p);
        }
    }

    // Surface normals (effects.hpp) of the particles first..last of cell (cx, cy, cz).
    void normal_block(int cx, int cy, int cz, unsigned first, unsigned last) {
        const Real *X = sx_.data(), *Y = sy_.data(), *Z = sz_.data(), *INV = inv_rho_.data();
        const SimParams<Real> p = p_;
        Real xi[kLanes], yi[kLanes], zi[kLanes], nx[kSumLanes][kLanes], ny[kSumLanes][kLanes], nz[kSumLanes][kLanes];
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = X[i]; yi[k] = Y[i]; zi[k] = Z[i];
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, cell_start_.data());
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real nxq[kLanes] = {}, nyq[kLanes] = {}, nzq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j], inv_rho_j = INV[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_normal(nxq[k], nyq[k], nzq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, inv_rho_j, p);
                }
            store_partial3(q, nxq, nyq, nzq, nx, ny, nz);
        }
        for (Partials* s : {&nx, &ny, &nz}) fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            snx_[i] = nx[0][i - first];
            sny_[i] = ny[0][i - first];
            snz_[i] = nz[0][i - first];
        }
    }

    // Foam's potentials (foam.hpp) and emission counts of the particles first..last of cell (cx, cy, cz).
    void foam_block(int cx, int cy, int cz, unsigned first, unsigned last, Real dt, std::uint64_t step) {
        const Real *X = sx_.data(), *Y = sy_.data(), *Z = sz_.data();
        const Real *VX = svx_.data(), *VY = svy_.data(), *VZ = svz_.data();
        const Real *NX = unx_.data(), *NY = uny_.data(), *NZ = unz_.data();
        const SimParams<Real> p = p_;
        const FoamParams<Real> f = fp_;
        Real xi[kLanes], yi[kLanes], zi[kLanes], vxi[kLanes], vyi[kLanes], vzi[kLanes], nxi[kLanes], nyi[kLanes],
            nzi[kLanes];
        Partials trapped, crest, count;
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = X[i]; yi[k] = Y[i]; zi[k] = Z[i];
            vxi[k] = VX[i]; vyi[k] = VY[i]; vzi[k] = VZ[i];
            nxi[k] = NX[i]; nyi[k] = NY[i]; nzi[k] = NZ[i];
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, cell_start_.data());
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real tq[kLanes] = {}, cq[kLanes] = {}, nq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j], vxj = VX[j], vyj = VY[j], vzj = VZ[j];
                    const Vec3<Real> nj{NX[j], NY[j], NZ[j]};
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_foam_pair(tq[k], cq[k], nq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, vxi[k] - vxj,
                                             vyi[k] - vyj, vzi[k] - vzj, Vec3<Real>{nxi[k], nyi[k], nzi[k]}, nj, p, f);
                }
            std::copy(tq, tq + kLanes, trapped[q]);
            std::copy(cq, cq + kLanes, crest[q]);
            std::copy(nq, nq + kLanes, count[q]);
        }
        for (Partials* s : {&trapped, &crest, &count}) fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            const std::uint32_t id = order_[i];
            const FoamPotentials<Real> u = foam_potentials(trapped[0][k], crest[0][k], count[0][k],
                                                           Vec3<Real>{VX[i], VY[i], VZ[i]}, Vec3<Real>{NX[i], NY[i], NZ[i]}, p);
            potentials_[id] = u;
            counts_[id] = emission_count(u, dt, step, id, f);
            slot_[id] = i;
        }
    }

    // Forces on the particles first..last of cell (cx, cy, cz), then their integration.
    template <unsigned Effects>
    void force_block(int cx, int cy, int cz, unsigned first, unsigned last, Maxima& maxima) {
        constexpr bool kNormals = has(Effects, kSurfaceTension);
        const Real *X = sx_.data(), *Y = sy_.data(), *Z = sz_.data();
        const Real *VX = svx_.data(), *VY = svy_.data(), *VZ = svz_.data();
        const Real *INV = inv_rho_.data(), *P = prs_.data();
        const Real *NX = snx_.data(), *NY = sny_.data(), *NZ = snz_.data();  // empty without surface tension
        const SimParams<Real> p = p_;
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
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, cell_start_.data());
        const NeighbourRows boundary_rows = boundary_rows_of<Effects>(cx, cy, cz);
        const Real *BX = boundary_.x.data(), *BY = boundary_.y.data(), *BZ = boundary_.z.data();
        const Real* BPSI = boundary_.psi_over_m.data();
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
            store_partial3(q, fxq, fyq, fzq, fx, fy, fz);
            if constexpr (has(Effects, kXsph)) store_partial3(q, uxq, uyq, uzq, ux, uy, uz);
        }
        for (Partials* s : {&fx, &fy, &fz}) fold_partials(*s);
        if constexpr (has(Effects, kXsph))
            for (Partials* s : {&ux, &uy, &uz}) fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            Vec3<Real> x{X[i], Y[i], Z[i]}, v{VX[i], VY[i], VZ[i]};
            const Vec3<Real> a = acceleration<Effects>(Vec3<Real>{fx[0][k], fy[0][k], fz[0][k]}, x, P[i], INV[i], p);
            const Vec3<Real> u = has(Effects, kXsph) ? Vec3<Real>{ux[0][k], uy[0][k], uz[0][k]} : Vec3<Real>{0, 0, 0};
            if (p.dfsph) {  // the velocity without pressure, for the density solve; dfsph_drift moves
                const Vec3<Real> w = kick(v, a, dt_now_);
                wvx_[i] = w.x; wvy_[i] = w.y; wvz_[i] = w.z;
                wux_[i] = u.x; wuy_[i] = u.y; wuz_[i] = u.z;
                maxima.a2 = std::max(maxima.a2, norm2(a.x, a.y, a.z));  // without pressure (dfsph.hpp)
                continue;
            }
            integrate<Effects>(x, v, a, u, dt_now_, p);
            finish_particle(i, x, v, a, maxima);
        }
    }

    // The end of sorted particle s's step: its new state into id order, its speed and acceleration
    // into the thread's maxima, and the non-finite check.
    void finish_particle(std::size_t s, Vec3<Real> x, Vec3<Real> v, Vec3<Real> a, Maxima& maxima) {
        maxima.a2 = std::max(maxima.a2, norm2(a.x, a.y, a.z));
        maxima.v2 = std::max(maxima.v2, norm2(v.x, v.y, v.z));
        const std::uint32_t id = order_[s];
        const int bad = nonfinite_quantity(prs_[Eigen::Index(s)], v, x);
        if (bad >= 0) {
#pragma omp critical(sphcore_nonfinite)
            first_bad_[bad] = std::min(first_bad_[bad], id);
        }
        x_[id] = x.x; y_[id] = x.y; z_[id] = x.z;
        vx_[id] = v.x; vy_[id] = v.y; vz_[id] = v.z;
    }

    void reduce_maxima() {
        v2max_ = a2max_ = 0;
        for (const Maxima& m : thread_max_) {
            v2max_ = std::max(v2max_, m.v2);
            a2max_ = std::max(a2max_, m.a2);
        }
    }

    // Positions of the particles first..last, one lane each (lanes past `last` repeat it).
    void load_positions(unsigned first, unsigned last, Real (&xi)[kLanes], Real (&yi)[kLanes], Real (&zi)[kLanes]) const {
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            xi[k] = sx_[i]; yi[k] = sy_[i]; zi[k] = sz_[i];
        }
    }

    // --- DFSPH (dfsph.hpp) ---

    // alpha_i and gs_i of every particle.
    void dfsph_factors() {
        with_effects<kObstacles>(effects_, [this](auto effects) {
            using E = decltype(effects);
            for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
                this->template dfsph_factor_block<E::value>(cx, cy, cz, first, last);
            });
        });
    }

    template <unsigned Effects>
    void dfsph_factor_block(int cx, int cy, int cz, unsigned first, unsigned last) {
        const Real *X = sx_.data(), *Y = sy_.data(), *Z = sz_.data();
        const SimParams<Real> p = p_;
        Real xi[kLanes], yi[kLanes], zi[kLanes];
        Partials gx, gy, gz, g2, bx, by, bz;
        load_positions(first, last, xi, yi, zi);
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, cell_start_.data());
        const NeighbourRows boundary_rows = boundary_rows_of<Effects>(cx, cy, cz);
        const Real *BX = boundary_.x.data(), *BY = boundary_.y.data(), *BZ = boundary_.z.data();
        const Real* BPSI = boundary_.psi_over_m.data();
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real gxq[kLanes] = {}, gyq[kLanes] = {}, gzq[kLanes] = {}, g2q[kLanes] = {};
            Real bxq[kLanes] = {}, byq[kLanes] = {}, bzq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_dfsph_factor(gxq[k], gyq[k], gzq[k], g2q[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, p);
                }
            if constexpr (has(Effects, kObstacles))
            for (int r = 0; r < boundary_rows.count; ++r)
                for (unsigned j = boundary_rows.begin[r]; j < boundary_rows.partial_end(r, q); ++j) {
                    const Real xj = BX[j], yj = BY[j], zj = BZ[j], psi_j = BPSI[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_boundary_gradient(bxq[k], byq[k], bzq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, psi_j, p);
                }
            store_partial3(q, gxq, gyq, gzq, gx, gy, gz);
            store_partial3(q, bxq, byq, bzq, bx, by, bz);
            std::copy(g2q, g2q + kLanes, g2[q]);
        }
        for (Partials* s : {&gx, &gy, &gz, &g2, &bx, &by, &bz}) fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            const Vec3<Real> gs = static_gradient(Vec3<Real>{bx[0][k], by[0][k], bz[0][k]}, Vec3<Real>{X[i], Y[i], Z[i]}, p);
            alpha_[i] = dfsph_alpha(Vec3<Real>{gx[0][k], gy[0][k], gz[0][k]}, g2[0][k], gs, p);
            gsx_[i] = gs.x; gsy_[i] = gs.y; gsz_[i] = gs.z;
        }
    }

    // One solve on the velocities (vx, vy, vz) (cell order), its pressure kappa (p / rho^2) holding
    // the last step's: the warm start (kappa from it, applied), then source passes and apply
    // passes until dfsph_done, each applied k added to kappa.
    void dfsph_solve(DfsphSolve solve, Column& vx, Column& vy, Column& vz, Column& kappa) {
        const std::uint64_t n = order_.size();
        dfsph_source_pass(solve, vx, vy, vz, &kappa);
        dfsph_apply_pass(kappa, vx, vy, vz, nullptr);
        int iterations = 0;
        std::uint64_t error = dfsph_source_pass(solve, vx, vy, vz, nullptr);
        while (!dfsph_done(solve, iterations, error, n, p_)) {
            dfsph_apply_pass(k_, vx, vy, vz, &kappa);
            error = dfsph_source_pass(solve, vx, vy, vz, nullptr);
            ++iterations;
        }
        if (solve == DfsphSolve::Density) {
            stats_.density_iterations = iterations;
            stats_.density_error = mean_error(error, n);
            stats_.density_iterations_total += iterations;
            prs_ = rho_ * rho_ * (kappa_ + kappa_v_);
        } else {
            stats_.divergence_iterations = iterations;
            stats_.divergence_error = mean_error(error, n);
            stats_.divergence_iterations_total += iterations;
        }
    }

    // Source pass: every particle's k_i into k_; returns the error sum. The warm start's (warm: the
    // solve's kappa) sets kappa_i from the last step's instead.
    std::uint64_t dfsph_source_pass(DfsphSolve solve, const Column& vx, const Column& vy, const Column& vz, Column* warm) {
        std::fill(thread_error_.begin(), thread_error_.end(), ErrorSum{});
        for_each_lane_block([&](int cx, int cy, int cz, unsigned first, unsigned last) {
            dfsph_source_block(cx, cy, cz, first, last, solve, vx, vy, vz, warm,
                               thread_error_[std::size_t(omp_get_thread_num())].units);
        });
        std::uint64_t sum = 0;
        for (const ErrorSum& e : thread_error_) sum += e.units;
        return sum;
    }

    void dfsph_source_block(int cx, int cy, int cz, unsigned first, unsigned last, DfsphSolve solve, const Column& vx,
                            const Column& vy, const Column& vz, Column* warm, std::uint64_t& error) {
        const Real *X = sx_.data(), *Y = sy_.data(), *Z = sz_.data();
        const Real *VX = vx.data(), *VY = vy.data(), *VZ = vz.data();
        const SimParams<Real> p = p_;
        Real xi[kLanes], yi[kLanes], zi[kLanes], vxi[kLanes], vyi[kLanes], vzi[kLanes];
        Partials div;
        load_positions(first, last, xi, yi, zi);
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            vxi[k] = VX[i]; vyi[k] = VY[i]; vzi[k] = VZ[i];
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, cell_start_.data());
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real dq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j], vxj = VX[j], vyj = VY[j], vzj = VZ[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_dfsph_divergence(dq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, vxi[k] - vxj,
                                                    vyi[k] - vyj, vzi[k] - vzj, p);
                }
            std::copy(dq, dq + kLanes, div[q]);
        }
        fold_partials(div);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            const Real excess = dfsph_excess(solve, div[0][k], Vec3<Real>{VX[i], VY[i], VZ[i]},
                                             Vec3<Real>{gsx_[i], gsy_[i], gsz_[i]}, rho_[i], dt_now_, p);
            if (warm) {
                (*warm)[i] = dfsph_warm_kappa(excess, (*warm)[i]);
                continue;
            }
            const DfsphSource<Real> s = dfsph_source(excess, alpha_[i], dt_now_, p);
            k_[i] = s.k;
            error += s.error;
        }
    }

    // Apply pass of the k in kk: v_i -= dt (sum_j m (k_i + k_j) grad W_ij + 2 k_i gs_i); with kappa,
    // k_i also into it.
    void dfsph_apply_pass(const Column& kk, Column& vx, Column& vy, Column& vz, Column* kappa) {
        for_each_lane_block([&](int cx, int cy, int cz, unsigned first, unsigned last) {
            dfsph_apply_block(cx, cy, cz, first, last, kk, vx, vy, vz, kappa);
        });
    }

    void dfsph_apply_block(int cx, int cy, int cz, unsigned first, unsigned last, const Column& kk, Column& vx,
                           Column& vy, Column& vz, Column* kappa) {
        const Real *X = sx_.data(), *Y = sy_.data(), *Z = sz_.data(), *KK = kk.data();
        const SimParams<Real> p = p_;
        Real xi[kLanes], yi[kLanes], zi[kLanes], ki[kLanes];
        Partials ax, ay, az;
        load_positions(first, last, xi, yi, zi);
        for (int k = 0; k < kLanes; ++k) ki[k] = KK[std::min(first + unsigned(k), last)];
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, cell_start_.data());
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real axq[kLanes] = {}, ayq[kLanes] = {}, azq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j], kj = KK[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_dfsph_pressure(axq[k], ayq[k], azq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, ki[k] + kj, p);
                }
            store_partial3(q, axq, ayq, azq, ax, ay, az);
        }
        for (Partials* s : {&ax, &ay, &az}) fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            const Vec3<Real> v = dfsph_apply(Vec3<Real>{vx[i], vy[i], vz[i]}, Vec3<Real>{ax[0][k], ay[0][k], az[0][k]}, KK[i],
                                             Vec3<Real>{gsx_[i], gsy_[i], gsz_[i]}, dt_now_);
            vx[i] = v.x; vy[i] = v.y; vz[i] = v.z;
            if (kappa) (*kappa)[i] += KK[i];
        }
    }

    // The step's end with DFSPH: each particle drifts with its solved velocity (stages.hpp: drift).
    void dfsph_drift() {
        with_effects<kObstacles>(effects_, [this](auto effects) { this->template dfsph_drift_pass<decltype(effects)::value>(); });
        reduce_maxima();
    }

    template <unsigned Effects>
    void dfsph_drift_pass() {
        const std::int64_t n = std::int64_t(order_.size());
        const SimParams<Real> p = p_;
        const Real dt = dt_now_;
        // thread_max_ holds the force pass's accelerations (without pressure): the speeds join them
#pragma omp parallel for schedule(static)
        for (std::int64_t s = 0; s < n; ++s) {
            Vec3<Real> x{sx_[s], sy_[s], sz_[s]}, v{wvx_[s], wvy_[s], wvz_[s]};
            drift<Effects>(x, v, Vec3<Real>{wux_[s], wuy_[s], wuz_[s]}, dt, p);
            finish_particle(std::size_t(s), x, v, Vec3<Real>{0, 0, 0}, thread_max_[std::size_t(omp_get_thread_num())]);
            kappa_id_[order_[std::size_t(s)]] = kappa_[s];  // the next step's warm starts
            kappa_v_id_[order_[std::size_t(s)]] = kappa_v_[s];
        }
    }

    // The sorted fluid of this step, as foam.hpp's advection reads it.
    struct FluidView {
        const Real *x, *y, *z, *vx, *vy, *vz;
        Vec3<Real> position(unsigned j) const { return {x[j], y[j], z[j]}; }
        Vec3<Real> velocity(unsigned j) const { return {vx[j], vy[j], vz[j]}; }
    };

    // Foam's pass (foam.hpp) on this step's start state; `step` numbers this step from 1.
    void foam_step(Real dt, std::uint64_t step) {
        const FluidView fluid{sx_.data(), sy_.data(), sz_.data(), svx_.data(), svy_.data(), svz_.data()};
        const unsigned* start = cell_start_.data();
        const std::int64_t n = std::int64_t(order_.size());
#pragma omp parallel for schedule(static)
        for (std::int64_t s = 0; s < n; ++s) {
            const Vec3<Real> u = outward_unit_normal(Vec3<Real>{snx_[s], sny_[s], snz_[s]}, fp_);
            unx_[s] = u.x; uny_[s] = u.y; unz_[s] = u.z;
        }
        for_each_lane_block([this, dt, step](int cx, int cy, int cz, unsigned first, unsigned last) {
            foam_block(cx, cy, cz, first, last, dt, step);
        });
        const std::int64_t m = std::int64_t(diffuse_.size());
        alive_.resize(diffuse_.size());
#pragma omp parallel for schedule(static)
        for (std::int64_t d = 0; d < m; ++d)
            alive_[std::size_t(d)] = advect_diffuse(diffuse_[std::size_t(d)], dt, fluid, start, p_, fp_);
        std::size_t kept = 0;
        for (std::size_t d = 0; d < diffuse_.size(); ++d)
            if (alive_[d]) diffuse_[kept++] = diffuse_[d];
        diffuse_.resize(kept);
        for (std::int64_t id = 0; id < n; ++id) {
            const unsigned count = counts_[std::size_t(id)];
            if (count == 0) continue;
            const unsigned s = slot_[std::size_t(id)];
            const unsigned room = diffuse_.size() < fp_.capacity ? unsigned(fp_.capacity - diffuse_.size()) : 0u;
            const unsigned placed = std::min(count, room);
            for (unsigned k = 0; k < placed; ++k)
                diffuse_.push_back(emit_diffuse(fluid.position(s), fluid.velocity(s),
                                                potentials_[std::size_t(id)].neighbours, dt, step,
                                                std::uint32_t(id), k, fp_));
            emitted_ += placed;
            dropped_ += count - placed;
        }
    }

    // The first particle (lowest id) of this step whose density, velocity or position went
    // non-finite, by quantity; raised as NonFiniteError.
    void throw_if_nonfinite() {
        for (int q = 0; q < 3; ++q) {
            if (first_bad_[q] == kNone) continue;
            const std::uint32_t id = first_bad_[q];
            first_bad_[0] = first_bad_[1] = first_bad_[2] = kNone;
            double values[3] = {0, 0, 0};
            if (q == 0) {
                for (std::size_t s = 0; s < order_.size(); ++s)
                    if (order_[s] == id) {
                        values[0] = double(rho_[Eigen::Index(s)]);
                        values[1] = double(prs_[Eigen::Index(s)]);
                    }
            } else {
                const Column* c[3] = {q == 1 ? &vx_ : &x_, q == 1 ? &vy_ : &y_, q == 1 ? &vz_ : &z_};
                for (int k = 0; k < 3; ++k) values[k] = double((*c[k])[id]);
            }
            throw NonFiniteError(steps_, id, kNonFiniteQuantities[q], nonfinite_values(q, values));
        }
    }

    std::vector<Maxima> thread_max_ = std::vector<Maxima>(std::size_t(omp_get_max_threads()));
    std::vector<ErrorSum> thread_error_ = std::vector<ErrorSum>(std::size_t(omp_get_max_threads()));
    PressureSolveStats stats_;
    bool adaptive_;
    unsigned effects_;  // the scene's mask (effects.hpp)
    bool foam_;     // the scene has foam: its pass after each step
    bool normals_;  // a normal pass: surface tension or foam
    Real dt_now_ = 0, v2max_ = 0, a2max_ = 0;
    int limiter_ = kLimitMax;

    static constexpr std::uint32_t kNone = 0xffffffffu;
    std::uint32_t first_bad_[3] = {kNone, kNone, kNone};
    SimParams<Real> p_;
    FoamParams<Real> fp_;
    double dt_;  // the scene's step in double, for the clock
    std::int64_t clock_steps_ = 0;  // the clock: time = clock_time_ + (steps_ - clock_steps_) dt
    double clock_time_ = 0.0;
    Column x_, y_, z_, vx_, vy_, vz_;                           // state, particle-id order
    Column sx_, sy_, sz_, svx_, svy_, svz_, rho_, inv_rho_, prs_;  // cell order, this step
    Column snx_, sny_, snz_;                                    // surface normals (cell order), if any
    Column unx_, uny_, unz_;                                    // foam: outward unit normals (cell order)
    // DFSPH (empty without it; cell order): alpha, gs, the source pass's k, the density and
    // divergence solves' pressures kappa, kappa_v (p / rho^2; *_id_: the same in id order, carried to
    // the next step's warm starts), the velocity v* the density solve works on, and XSPH's
    // correction for the drift
    Column alpha_, gsx_, gsy_, gsz_, k_, kappa_, kappa_v_, kappa_id_, kappa_v_id_, wvx_, wvy_, wvz_, wux_, wuy_, wuz_;
    std::vector<std::uint32_t> order_;                          // cell-order slot -> particle id
    std::vector<unsigned> keys_, fill_;
    std::vector<unsigned> cell_start_;
    BoundaryParticles<Real> boundary_;  // the obstacles' (empty without them)
    // foam (empty without it): the diffuse particles; per fluid particle (id order) the last
    // step's potentials, emission count and sorted slot; per diffuse particle, whether it lives on
    std::vector<DiffuseParticle<Real>> diffuse_;
    std::vector<FoamPotentials<Real>> potentials_;
    std::vector<unsigned> counts_, slot_;
    std::vector<unsigned char> alive_;
    std::uint64_t emitted_ = 0, dropped_ = 0;
    std::int64_t steps_ = 0;
};

}  // namespace

std::unique_ptr<Solver> make_cpu_solver(const SceneConfig& scene, Precision precision, const void* positions,
                                        const void* velocities, std::size_t n) {
    return make_for_precision<CpuSolver>(scene, precision, positions, velocities, n);
}

}  // namespace sphcore
