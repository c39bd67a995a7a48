// Foam's pass on the CPU backend: cpu_foam.hpp.
#include "cpu_foam.hpp"

#include <omp.h>

#include <algorithm>
#include <stdexcept>
#include <string>

#include "sphcore/solver.hpp"

namespace sphcore {
namespace {

// The sorted fluid of this step, as foam.hpp's advection reads it.
template <class Real>
struct FluidView {
    const Real *x, *y, *z, *vx, *vy, *vz;
    Vec3<Real> position(unsigned j) const { return {x[j], y[j], z[j]}; }
    Vec3<Real> velocity(unsigned j) const { return {vx[j], vy[j], vz[j]}; }
};

}  // namespace

template <class Real>
CpuFoam<Real>::CpuFoam(const SceneConfig& scene, const Fluid& fluid) : f_(fluid), fp_(make_foam_params<Real>(scene)) {}

template <class Real>
void CpuFoam<Real>::resize(std::size_t n) {
    for (Column* c : {&unx_, &uny_, &unz_}) c->resize(Eigen::Index(n));
    potentials_.assign(n, FoamPotentials<Real>{});
    counts_.assign(n, 0u);
    slot_.resize(n);
}

template <class Real>
std::size_t CpuFoam<Real>::memory_bytes() const {
    return diffuse_.capacity() * sizeof(DiffuseParticle<Real>) + potentials_.size() * sizeof(FoamPotentials<Real>) +
           std::size_t(unx_.size()) * 3 * sizeof(Real) + (counts_.size() + slot_.size()) * sizeof(unsigned) + alive_.size();
}

template <class Real>
void CpuFoam<Real>::read(Real* out) const {
    for (const DiffuseParticle<Real>& d : diffuse_) {
        const Real values[Solver::kDiffuseValues] = {d.x.x, d.x.y, d.x.z, d.lifetime, d.v.x, d.v.y, d.v.z, d.kind};
        out = std::copy(values, values + Solver::kDiffuseValues, out);
    }
}

template <class Real>
void CpuFoam<Real>::set(const Real* in, std::size_t n) {
    if (n > fp_.capacity)
        throw std::invalid_argument("foam: " + std::to_string(n) + " diffuse particles given, the capacity is " +
                                    std::to_string(fp_.capacity));
    diffuse_.resize(n);
    for (std::size_t k = 0; k < n; ++k, in += Solver::kDiffuseValues)
        diffuse_[k] = {{in[0], in[1], in[2]}, in[3], {in[4], in[5], in[6]}, in[7]};
}

template <class Real>
void CpuFoam<Real>::read_potentials(Real* out) const {
    for (const FoamPotentials<Real>& u : potentials_) {
        const Real values[Solver::kPotentialValues] = {u.trapped_air, u.wave_crest, u.kinetic_energy, Real(u.neighbours)};
        out = std::copy(values, values + Solver::kPotentialValues, out);
    }
}

template <class Real>
// Foam's potentials (foam.hpp) and emission counts of the particles first..last of cell (cx, cy, cz).
void CpuFoam<Real>::potentials_block(int cx, int cy, int cz, unsigned first, unsigned last, Real dt, std::uint64_t step) {
    const Real *X = f_.sx.data(), *Y = f_.sy.data(), *Z = f_.sz.data();
    const Real *VX = f_.svx.data(), *VY = f_.svy.data(), *VZ = f_.svz.data();
    const Real *NX = unx_.data(), *NY = uny_.data(), *NZ = unz_.data();
    const SimParams<Real> p = f_.p;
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
    const NeighbourRows rows = neighbour_rows(cx, cy, cz, p, f_.cells.view());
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
    for (Partials* s : {&trapped, &crest, &count}) Fluid::fold_partials(*s);
    for (unsigned i = first; i <= last; ++i) {
        const int k = int(i - first);
        const std::uint32_t id = f_.order[i];
        const FoamPotentials<Real> u = foam_potentials(trapped[0][k], crest[0][k], count[0][k],
                                                       Vec3<Real>{VX[i], VY[i], VZ[i]}, Vec3<Real>{NX[i], NY[i], NZ[i]}, p);
        potentials_[id] = u;
        counts_[id] = emission_count(u, dt, step, id, f);
        slot_[id] = i;
    }
}

template <class Real>
// Foam's pass (foam.hpp) on this step's start state; `step` numbers this step from 1.
void CpuFoam<Real>::step(Real dt, std::uint64_t step) {
    const FluidView<Real> fluid{f_.sx.data(), f_.sy.data(), f_.sz.data(), f_.svx.data(), f_.svy.data(), f_.svz.data()};
    const CellStarts start = f_.cells.view();
    const std::int64_t n = std::int64_t(f_.order.size());
#pragma omp parallel for schedule(static)
    for (std::int64_t s = 0; s < n; ++s) {
        const Vec3<Real> u = outward_unit_normal(Vec3<Real>{f_.snx[s], f_.sny[s], f_.snz[s]}, fp_);
        unx_[s] = u.x; uny_[s] = u.y; unz_[s] = u.z;
    }
    f_.for_each_lane_block([this, dt, step](int cx, int cy, int cz, unsigned first, unsigned last) {
        potentials_block(cx, cy, cz, first, last, dt, step);
    });
    const std::int64_t m = std::int64_t(diffuse_.size());
    alive_.resize(diffuse_.size());
#pragma omp parallel for schedule(static)
    for (std::int64_t d = 0; d < m; ++d)
        alive_[std::size_t(d)] = advect_diffuse(diffuse_[std::size_t(d)], dt, fluid, start, f_.p, fp_);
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

template class CpuFoam<float>;
template class CpuFoam<double>;

}  // namespace sphcore
