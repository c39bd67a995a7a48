// CPU backend: Eigen column arrays kept in cell order (counting sort each step), OpenMP over
// particles, SIMD over the contiguous neighbour rows. Physics: stages.hpp.
#include <Eigen/Core>
#include <algorithm>
#include <cstring>
#include <vector>

#include "sphcore/grid.hpp"
#include "sphcore/solver.hpp"
#include "sphcore/stages.hpp"

namespace sphcore {
namespace {

template <class Real>
class CpuSolver final : public Solver {
    using Column = Eigen::Array<Real, Eigen::Dynamic, 1>;

public:
    CpuSolver(const SceneConfig& scene, const Real* positions, const Real* velocities, std::size_t n)
        : p_(make_params<Real>(scene)),
          dt_(scene.time_step),
          cell_start_(std::size_t(make_grid_shape(scene).cells()) + 1) {
        load(positions, velocities, n);
    }

    void step(std::int64_t n) override {
        for (std::int64_t s = 0; s < n; ++s) {
            sort_by_cell();
            density_and_pressure();
            forces_and_integrate();
            ++steps_;
            time_ = double(steps_) * dt_;
        }
    }

    void read(Field f, void* dst) const override {
        Real* out = static_cast<Real*>(dst);
        const std::size_t n = ids_.size();
        const Column* cols[3] = {nullptr, nullptr, nullptr};
        switch (f) {
            case Field::Positions: cols[0] = &x_; cols[1] = &y_; cols[2] = &z_; break;
            case Field::Velocities: cols[0] = &vx_; cols[1] = &vy_; cols[2] = &vz_; break;
            case Field::Densities: cols[0] = &rho_; break;
            case Field::Pressures: cols[0] = &prs_; break;
        }
        const int c = field_components(f);
        for (std::size_t i = 0; i < n; ++i)
            for (int a = 0; a < c; ++a) out[std::size_t(ids_[i]) * c + a] = (*cols[a])[Eigen::Index(i)];
    }

    void set_state(const void* positions, const void* velocities, std::size_t n) override {
        load(static_cast<const Real*>(positions), static_cast<const Real*>(velocities), n);
    }

    std::size_t n_particles() const override { return ids_.size(); }
    Precision precision() const override { return sizeof(Real) == 4 ? Precision::Float32 : Precision::Float64; }
    std::string backend() const override { return "cpu"; }
    double time() const override { return time_; }
    std::int64_t steps() const override { return steps_; }
    std::vector<std::pair<std::string, std::size_t>> memory() const override {
        const std::size_t n = ids_.size();
        return {{"state", n * (14 * sizeof(Real) + 2 * sizeof(std::uint32_t))},
                {"sort", n * 2 * sizeof(unsigned) + fill_.size() * sizeof(unsigned)},
                {"grid", cell_start_.size() * sizeof(unsigned)}};
    }

private:
    void load(const Real* positions, const Real* velocities, std::size_t n) {
        const Eigen::Index m = Eigen::Index(n);
        for (Column* c : {&x_, &y_, &z_, &vx_, &vy_, &vz_, &rho_, &prs_, &next_x_, &next_y_, &next_z_, &next_vx_,
                          &next_vy_, &next_vz_})
            c->resize(m);
        ids_.resize(n);
        for (std::size_t i = 0; i < n; ++i) {
            x_[Eigen::Index(i)] = positions[3 * i];
            y_[Eigen::Index(i)] = positions[3 * i + 1];
            z_[Eigen::Index(i)] = positions[3 * i + 2];
            vx_[Eigen::Index(i)] = velocities[3 * i];
            vy_[Eigen::Index(i)] = velocities[3 * i + 1];
            vz_[Eigen::Index(i)] = velocities[3 * i + 2];
            ids_[i] = std::uint32_t(i);
        }
        keys_.resize(n);
        order_.resize(n);
        next_ids_.resize(n);
        // the state's densities and pressures, so that a fresh solver reports them before any step
        sort_by_cell();
        density_and_pressure();
    }

    // Counting sort by cell key (stable), then gather every column into cell order.
    void sort_by_cell() {
        const std::int64_t n = std::int64_t(ids_.size());
        std::fill(cell_start_.begin(), cell_start_.end(), 0u);
#pragma omp parallel for schedule(static)
        for (std::int64_t i = 0; i < n; ++i) {
            int cx, cy, cz;
            cell_of(x_[i], y_[i], z_[i], p_, cx, cy, cz);
            keys_[std::size_t(i)] = cell_key(cx, cy, cz, p_);
        }
        for (std::int64_t i = 0; i < n; ++i) ++cell_start_[keys_[std::size_t(i)] + 1];
        for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
        fill_ = cell_start_;
        for (std::int64_t i = 0; i < n; ++i) order_[fill_[keys_[std::size_t(i)]]++] = std::uint32_t(i);

        gather(x_, next_x_); gather(y_, next_y_); gather(z_, next_z_);
        gather(vx_, next_vx_); gather(vy_, next_vy_); gather(vz_, next_vz_);
#pragma omp parallel for schedule(static)
        for (std::int64_t i = 0; i < n; ++i) next_ids_[std::size_t(i)] = ids_[order_[std::size_t(i)]];
        ids_.swap(next_ids_);
    }

    void gather(Column& col, Column& scratch) {
        const std::int64_t n = col.size();
#pragma omp parallel for schedule(static)
        for (std::int64_t i = 0; i < n; ++i) scratch[i] = col[order_[std::size_t(i)]];
        col.swap(scratch);
    }

    void density_and_pressure() {
        const std::int64_t n = std::int64_t(ids_.size());
        const Real *X = x_.data(), *Y = y_.data(), *Z = z_.data();
        const unsigned* start = cell_start_.data();
        const SimParams<Real>& p = p_;
#pragma omp parallel for schedule(static)
        for (std::int64_t i = 0; i < n; ++i) {
            const Real xi = X[i], yi = Y[i], zi = Z[i];
            int cx, cy, cz;
            cell_of(xi, yi, zi, p, cx, cy, cz);
            Real rho = 0;
            for_each_neighbour_row(cx, cy, cz, p, start, [&](unsigned b, unsigned e) {
#pragma omp simd reduction(+ : rho)
                for (unsigned j = b; j < e; ++j) {
                    const Real dx = xi - X[j], dy = yi - Y[j], dz = zi - Z[j];
                    rho += density_term(dx * dx + dy * dy + dz * dz, p);
                }
            });
            rho_[i] = rho;
            prs_[i] = pressure_of(rho, p);
        }
    }

    void forces_and_integrate() {
        const std::int64_t n = std::int64_t(ids_.size());
        const Real *X = x_.data(), *Y = y_.data(), *Z = z_.data();
        const Real *VX = vx_.data(), *VY = vy_.data(), *VZ = vz_.data();
        const Real *RHO = rho_.data(), *P = prs_.data();
        const unsigned* start = cell_start_.data();
        const SimParams<Real>& p = p_;
#pragma omp parallel for schedule(static)
        for (std::int64_t i = 0; i < n; ++i) {
            const Real xi = X[i], yi = Y[i], zi = Z[i];
            const Real vxi = VX[i], vyi = VY[i], vzi = VZ[i], pi = P[i];
            int cx, cy, cz;
            cell_of(xi, yi, zi, p, cx, cy, cz);
            Real fx = 0, fy = 0, fz = 0;
            for_each_neighbour_row(cx, cy, cz, p, start, [&](unsigned b, unsigned e) {
#pragma omp simd reduction(+ : fx, fy, fz)
                for (unsigned j = b; j < e; ++j) {
                    const Vec3<Real> dx{xi - X[j], yi - Y[j], zi - Z[j]};
                    const Vec3<Real> dv{VX[j] - vxi, VY[j] - vyi, VZ[j] - vzi};
                    const Vec3<Real> f = pair_force(dx, dot(dx, dx), dv, pi + P[j], Real(1) / RHO[j], p);
                    fx += f.x; fy += f.y; fz += f.z;
                }
            });
            Vec3<Real> x{xi, yi, zi}, v{vxi, vyi, vzi};
            integrate(x, v, acceleration(Vec3<Real>{fx, fy, fz}, RHO[i], p), p);
            next_x_[i] = x.x; next_y_[i] = x.y; next_z_[i] = x.z;
            next_vx_[i] = v.x; next_vy_[i] = v.y; next_vz_[i] = v.z;
        }
        x_.swap(next_x_); y_.swap(next_y_); z_.swap(next_z_);
        vx_.swap(next_vx_); vy_.swap(next_vy_); vz_.swap(next_vz_);
    }

    SimParams<Real> p_;
    double dt_;  // the scene's step in double, for the clock
    Column x_, y_, z_, vx_, vy_, vz_, rho_, prs_;                       // cell order
    Column next_x_, next_y_, next_z_, next_vx_, next_vy_, next_vz_;     // double buffers
    std::vector<std::uint32_t> ids_, next_ids_;                         // cell-order slot -> particle id
    std::vector<unsigned> keys_, order_, fill_;
    std::vector<unsigned> cell_start_;
    double time_ = 0.0;
    std::int64_t steps_ = 0;
};

}  // namespace

std::unique_ptr<Solver> make_cpu_solver(const SceneConfig& scene, Precision precision, const void* positions,
                                        const void* velocities, std::size_t n) {
    if (precision == Precision::Float32)
        return std::make_unique<CpuSolver<float>>(scene, static_cast<const float*>(positions),
                                                  static_cast<const float*>(velocities), n);
    return std::make_unique<CpuSolver<double>>(scene, static_cast<const double*>(positions),
                                               static_cast<const double*>(velocities), n);
}

}  // namespace sphcore
