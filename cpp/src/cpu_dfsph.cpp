// DFSPH on the CPU backend (Bender & Koschier 2015, SCA; 2017, IEEE TVCG 23(3); the per-particle
// terms: dfsph.hpp): after the density pass, the factors alpha_i and the walls' gradients gs_i, then
// the divergence solve on the sorted velocities; after the force pass (which predicted
// v* = v + dt a_nonpressure), the density solve on v*, then each particle drifts with its solved
// velocity. A solve: the warm start (the last step's pressure applied), then source and apply
// passes until dfsph_done. Three neighbour passes a step and two an iteration, each over
// cpu_fluid.hpp's lane blocks in grid.hpp's summation order, as the CUDA backend's (cuda/dfsph.cu).
#include <omp.h>

#include <algorithm>
#include <cstdint>

#include "cpu_pressure_solver.hpp"
#include "sphcore/dfsph.hpp"

namespace sphcore {
namespace {

template <class Real>
class CpuDfsph final : public CpuPressureSolver<Real> {
    using Fluid = CpuFluid<Real>;
    using Column = typename Fluid::Column;
    using Partials = typename Fluid::Partials;
    static constexpr int kLanes = Fluid::kLanes;
    // one thread's share of a solve's error sum (dfsph.hpp: fixed point), padded to its own cache line
    struct alignas(64) ErrorSum {
        std::uint64_t units = 0;
    };

public:
    explicit CpuDfsph(Fluid& fluid) : f_(fluid) {}

    void resize(std::size_t n) override {
        const Eigen::Index m = Eigen::Index(n);
        for (Column* c : {&alpha_, &gsx_, &gsy_, &gsz_, &k_, &kappa_, &kappa_v_, &kappa_id_, &kappa_v_id_}) c->resize(m);
        kappa_id_.setZero();
        kappa_v_id_.setZero();
    }

    void gather() override {
        const std::int64_t n = std::int64_t(f_.size());
#pragma omp parallel for schedule(static)
        for (std::int64_t s = 0; s < n; ++s) {
            const std::uint32_t id = f_.order[std::size_t(s)];
            kappa_[s] = kappa_id_[id];
            kappa_v_[s] = kappa_v_id_[id];
        }
    }

    void after_density() override {
        factors();
        stats_.divergence_iterations = 0;
        stats_.divergence_error = 0.0;
        if (f_.p.dfsph_divergence_free) run_solve(DfsphSolve::Divergence, f_.svx, f_.svy, f_.svz, kappa_v_);
    }

    void after_forces() override {
        run_solve(DfsphSolve::Density, f_.pvx, f_.pvy, f_.pvz, kappa_);
        drift_all();
    }

    std::size_t values_per_particle() const override { return 9; }

    void read_warm_start(Field f, Real* out) const override {  // id order
        const Column& col = f == Field::DensityWarmStart ? kappa_id_ : kappa_v_id_;
        for (Eigen::Index i = 0; i < col.size(); ++i) out[i] = col[i];
    }

    void set_warm_start(const Real* kappa, const Real* kappa_v) override {
        for (Eigen::Index i = 0; i < kappa_id_.size(); ++i) { kappa_id_[i] = kappa[i]; kappa_v_id_[i] = kappa_v[i]; }
    }

    PressureSolveStats stats() const override { return stats_; }

private:
    // alpha_i and gs_i of every particle.
    void factors() {
        with_effects<kObstacles>(f_.effects, [this](auto effects) {
            using E = decltype(effects);
            f_.for_each_lane_block([this](int cx, int cy, int cz, unsigned first, unsigned last) {
                this->template factor_block<E::value>(cx, cy, cz, first, last);
            });
        });
    }

    template <unsigned Effects>
    void factor_block(int cx, int cy, int cz, unsigned first, unsigned last) {
        const Real *X = f_.sx.data(), *Y = f_.sy.data(), *Z = f_.sz.data();
        const SimParams<Real> p = f_.p;
        Real xi[kLanes], yi[kLanes], zi[kLanes];
        Partials gx, gy, gz, g2, bx, by, bz;
        f_.load_positions(first, last, xi, yi, zi);
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, f_.cells.view());
        const NeighbourRows boundary_rows = f_.template boundary_rows_of<Effects>(cx, cy, cz);
        const Real *BX = f_.boundary.x.data(), *BY = f_.boundary.y.data(), *BZ = f_.boundary.z.data();
        const Real* BPSI = f_.boundary.psi_over_m.data();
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
            Fluid::store_partial3(q, gxq, gyq, gzq, gx, gy, gz);
            Fluid::store_partial3(q, bxq, byq, bzq, bx, by, bz);
            std::copy(g2q, g2q + kLanes, g2[q]);
        }
        for (Partials* s : {&gx, &gy, &gz, &g2, &bx, &by, &bz}) Fluid::fold_partials(*s);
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
    void run_solve(DfsphSolve solve, Column& vx, Column& vy, Column& vz, Column& kappa) {
        const std::uint64_t n = f_.order.size();
        source_pass(solve, vx, vy, vz, &kappa);
        apply_pass(kappa, vx, vy, vz, nullptr);
        int iterations = 0;
        std::uint64_t error = source_pass(solve, vx, vy, vz, nullptr);
        while (!dfsph_done(solve, iterations, error, n, f_.p)) {
            apply_pass(k_, vx, vy, vz, &kappa);
            error = source_pass(solve, vx, vy, vz, nullptr);
            ++iterations;
        }
        if (solve == DfsphSolve::Density) {
            stats_.density_iterations = iterations;
            stats_.density_error = mean_error(error, n);
            stats_.density_iterations_total += iterations;
            f_.prs = f_.rho * f_.rho * (kappa_ + kappa_v_);
        } else {
            stats_.divergence_iterations = iterations;
            stats_.divergence_error = mean_error(error, n);
            stats_.divergence_iterations_total += iterations;
        }
    }

    // Source pass: every particle's k_i into k_; returns the error sum. The warm start's (warm: the
    // solve's kappa) sets kappa_i from the last step's instead.
    std::uint64_t source_pass(DfsphSolve solve, const Column& vx, const Column& vy, const Column& vz, Column* warm) {
        std::fill(thread_error_.begin(), thread_error_.end(), ErrorSum{});
        f_.for_each_lane_block([&](int cx, int cy, int cz, unsigned first, unsigned last) {
            source_block(cx, cy, cz, first, last, solve, vx, vy, vz, warm,
                               thread_error_[std::size_t(omp_get_thread_num())].units);
        });
        std::uint64_t sum = 0;
        for (const ErrorSum& e : thread_error_) sum += e.units;
        return sum;
    }

    void source_block(int cx, int cy, int cz, unsigned first, unsigned last, DfsphSolve solve, const Column& vx,
                            const Column& vy, const Column& vz, Column* warm, std::uint64_t& error) {
        const Real *X = f_.sx.data(), *Y = f_.sy.data(), *Z = f_.sz.data();
        const Real *VX = vx.data(), *VY = vy.data(), *VZ = vz.data();
        const SimParams<Real> p = f_.p;
        Real xi[kLanes], yi[kLanes], zi[kLanes], vxi[kLanes], vyi[kLanes], vzi[kLanes];
        Partials div;
        f_.load_positions(first, last, xi, yi, zi);
        for (int k = 0; k < kLanes; ++k) {
            const unsigned i = std::min(first + unsigned(k), last);
            vxi[k] = VX[i]; vyi[k] = VY[i]; vzi[k] = VZ[i];
        }
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, f_.cells.view());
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
        Fluid::fold_partials(div);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            const Real excess = dfsph_excess(solve, div[0][k], Vec3<Real>{VX[i], VY[i], VZ[i]},
                                             Vec3<Real>{gsx_[i], gsy_[i], gsz_[i]}, f_.rho[i], f_.dt, p);
            if (warm) {
                (*warm)[i] = dfsph_warm_kappa(excess, (*warm)[i]);
                continue;
            }
            const DfsphSource<Real> s = dfsph_source(excess, alpha_[i], f_.dt, p);
            k_[i] = s.k;
            error += s.error;
        }
    }

    // Apply pass of the k in kk: v_i -= dt (sum_j m (k_i + k_j) grad W_ij + 2 k_i gs_i); with kappa,
    // k_i also into it.
    void apply_pass(const Column& kk, Column& vx, Column& vy, Column& vz, Column* kappa) {
        f_.for_each_lane_block([&](int cx, int cy, int cz, unsigned first, unsigned last) {
            apply_block(cx, cy, cz, first, last, kk, vx, vy, vz, kappa);
        });
    }

    void apply_block(int cx, int cy, int cz, unsigned first, unsigned last, const Column& kk, Column& vx,
                           Column& vy, Column& vz, Column* kappa) {
        const Real *X = f_.sx.data(), *Y = f_.sy.data(), *Z = f_.sz.data(), *KK = kk.data();
        const SimParams<Real> p = f_.p;
        Real xi[kLanes], yi[kLanes], zi[kLanes], ki[kLanes];
        Partials ax, ay, az;
        f_.load_positions(first, last, xi, yi, zi);
        for (int k = 0; k < kLanes; ++k) ki[k] = KK[std::min(first + unsigned(k), last)];
        const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, f_.cells.view());
        for (unsigned q = 0; q < kSumLanes; ++q) {
            Real axq[kLanes] = {}, ayq[kLanes] = {}, azq[kLanes] = {};
            for (int r = 0; r < rows.count; ++r)
                for (unsigned j = rows.begin[r]; j < rows.partial_end(r, q); ++j) {
                    const Real xj = X[j], yj = Y[j], zj = Z[j], kj = KK[j];
#pragma omp simd
                    for (int k = 0; k < kLanes; ++k)
                        accumulate_dfsph_pressure(axq[k], ayq[k], azq[k], xi[k] - xj, yi[k] - yj, zi[k] - zj, ki[k] + kj, p);
                }
            Fluid::store_partial3(q, axq, ayq, azq, ax, ay, az);
        }
        for (Partials* s : {&ax, &ay, &az}) Fluid::fold_partials(*s);
        for (unsigned i = first; i <= last; ++i) {
            const int k = int(i - first);
            const Vec3<Real> v = dfsph_apply(Vec3<Real>{vx[i], vy[i], vz[i]}, Vec3<Real>{ax[0][k], ay[0][k], az[0][k]}, KK[i],
                                             Vec3<Real>{gsx_[i], gsy_[i], gsz_[i]}, f_.dt);
            vx[i] = v.x; vy[i] = v.y; vz[i] = v.z;
            if (kappa) (*kappa)[i] += KK[i];
        }
    }

    // The step's end with DFSPH: each particle drifts with its solved velocity (stages.hpp: drift).
    void drift_all() {
        with_effects<kObstacles | kMeshesOrMotion>(f_.effects,
                                                   [this](auto effects) { this->template drift_pass<decltype(effects)::value>(); });
        f_.reduce_maxima();
    }

    template <unsigned Effects>
    void drift_pass() {
        const std::int64_t n = std::int64_t(f_.order.size());
        const SimParams<Real> p = f_.p;
        const Real dt = f_.dt;
        // the threads' maxima hold the force pass's accelerations (without pressure): the speeds join them
#pragma omp parallel for schedule(static)
        for (std::int64_t s = 0; s < n; ++s) {
            Vec3<Real> x{f_.sx[s], f_.sy[s], f_.sz[s]}, v{f_.pvx[s], f_.pvy[s], f_.pvz[s]};
            drift<Effects>(x, v, Vec3<Real>{f_.pux[s], f_.puy[s], f_.puz[s]}, dt, p);
            f_.finish_particle(std::size_t(s), x, v, Vec3<Real>{0, 0, 0}, f_.thread_maxima());
            kappa_id_[f_.order[std::size_t(s)]] = kappa_[s];  // the next step's warm starts
            kappa_v_id_[f_.order[std::size_t(s)]] = kappa_v_[s];
        }
    }

    Fluid& f_;
    std::vector<ErrorSum> thread_error_ = std::vector<ErrorSum>(std::size_t(omp_get_max_threads()));
    PressureSolveStats stats_;
    // cell order: alpha, gs, the source pass's k, the density and divergence solves' pressures
    // kappa, kappa_v (p / rho^2); id order (*_id_): the same carried to the next step's warm starts
    Column alpha_, gsx_, gsy_, gsz_, k_, kappa_, kappa_v_, kappa_id_, kappa_v_id_;
};

}  // namespace

template <class Real>
std::unique_ptr<CpuPressureSolver<Real>> make_cpu_dfsph(CpuFluid<Real>& fluid) {
    return std::make_unique<CpuDfsph<Real>>(fluid);
}

template std::unique_ptr<CpuPressureSolver<float>> make_cpu_dfsph(CpuFluid<float>&);
template std::unique_ptr<CpuPressureSolver<double>> make_cpu_dfsph(CpuFluid<double>&);

}  // namespace sphcore
