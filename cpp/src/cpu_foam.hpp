// Foam on the CPU backend (Ihmsen et al. 2012; the terms: foam.hpp): the diffuse particles, and
// their pass after each fluid step, on the step's start state (the sorted fluid of cpu_fluid.hpp
// and its surface normals): each fluid particle's potentials and emission count (a neighbour pass),
// the diffuse particles advected and the dead removed, then the new ones appended in fluid-id
// order, as the CUDA backend's scans place them (cuda/foam.cu).
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "cpu_fluid.hpp"
#include "sphcore/foam.hpp"

namespace sphcore {

template <class Real>
class CpuFoam {
    using Fluid = CpuFluid<Real>;
    using Column = typename Fluid::Column;
    using Partials = typename Fluid::Partials;
    static constexpr int kLanes = Fluid::kLanes;

public:
    CpuFoam(const SceneConfig& scene, const Fluid& fluid);
    // A new state of n fluid particles (the diffuse particles stay).
    void resize(std::size_t n);
    // The pass of step number `step` (from 1) of length dt.
    void step(Real dt, std::uint64_t step);
    std::size_t memory_bytes() const;

    // The diffuse particles, Solver::kDiffuseValues values each (Solver::read_diffuse's layout).
    std::size_t size() const { return diffuse_.size(); }
    void read(Real* out) const;
    void set(const Real* in, std::size_t n);  // throws std::invalid_argument beyond the capacity
    void read_potentials(Real* out) const;    // Solver::kPotentialValues a fluid particle, id order
    std::pair<std::uint64_t, std::uint64_t> counts() const { return {emitted_, dropped_}; }

private:
    void potentials_block(int cx, int cy, int cz, unsigned first, unsigned last, Real dt, std::uint64_t step);

    const Fluid& f_;
    FoamParams<Real> fp_;
    Column unx_, uny_, unz_;  // outward unit normals (cell order)
    // the diffuse particles; per fluid particle (id order) the last step's potentials, emission
    // count and sorted slot; per diffuse particle, whether it lives on
    std::vector<DiffuseParticle<Real>> diffuse_;
    std::vector<FoamPotentials<Real>> potentials_;
    std::vector<unsigned> counts_, slot_;
    std::vector<unsigned char> alive_;
    std::uint64_t emitted_ = 0, dropped_ = 0;
};

}  // namespace sphcore
