// A pressure solver on the CPU backend (pressure_solver.hpp): a strategy the host solver calls at
// the fixed points of the step (step_passes.hpp), working on the shared fluid (cpu_fluid.hpp) with
// state of its own. Each solver is one file (cpu_dfsph.cpp); make_cpu_pressure_solver
// (cpu_pressure_solvers.cpp) is the registry.
#pragma once

#include <cstddef>
#include <memory>

#include "cpu_fluid.hpp"
#include "sphcore/solver.hpp"

namespace sphcore {

template <class Real>
class CpuPressureSolver {
public:
    virtual ~CpuPressureSolver() = default;
    // A new state of n particles: the solver's own per-particle state sized and cleared (no
    // pressure to warm-start from).
    virtual void resize(std::size_t n) = 0;
    // The sort has just put particle order[s] at slot s: what the solver carries from step to step
    // (id order) into this step's cell order.
    virtual void gather() = 0;
    // Step point 2 (after the density pass) and 5 (after the force pass).
    virtual void after_density() = 0;
    virtual void after_forces() = 0;
    // Its per-particle values, for the backend's memory report.
    virtual std::size_t values_per_particle() const = 0;
    // The warm starts a checkpoint carries (Solver::set_warm_start); a solver without throws
    // std::invalid_argument(Solver::kNoDfsph).
    virtual void read_warm_start(Field f, Real* out) const = 0;
    virtual void set_warm_start(const Real* kappa, const Real* kappa_v) = 0;
    virtual PressureSolveStats stats() const = 0;
};

// The scene's solver, working on `fluid` (which outlives it).
template <class Real>
std::unique_ptr<CpuPressureSolver<Real>> make_cpu_pressure_solver(PressureSolverKind kind, CpuFluid<Real>& fluid);

// Each solver's factory, in its own file.
template <class Real>
std::unique_ptr<CpuPressureSolver<Real>> make_cpu_dfsph(CpuFluid<Real>& fluid);

}  // namespace sphcore
