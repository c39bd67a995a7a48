// The pressure solver on the CUDA backend, as a strategy: the host solver (cuda_solver.cu) makes
// one (make_cuda_pressure_solver, the registry in pressure_solvers.cu) and calls it at fixed
// points of each step, whose order of passes is
//   sort and density (the equation of state's pressure: stages.hpp), after_density,
//   surface normals, forces and integration, after_forces, foam.
// WCSPH (an equation of state: Mueller et al. 2003's linear one, or Tait's, Becker & Teschner
// 2007) has no passes of its own: its pressure comes from the density pass. DFSPH (Bender &
// Koschier 2015; cuda/dfsph.cu) runs its factors and divergence solve after the density pass, lets
// the force pass leave v* and XSPH's u instead of integrating (predicted_velocity, predicted_xsph),
// and runs its density solve and the drift after it. Besides its passes, a solver says whether the
// step's kernels may start early, which per-particle values the sort carries for it from step to
// step, what the step's checks read back of its solves, and owns its device memory. These are
// host-side calls, made as a step is captured into a graph (and at load and at the checks), never
// per step: a graph's replay runs the kernels alone.
#pragma once

#include <cstddef>
#include <memory>
#include <stdexcept>

#include "device.cuh"
#include "sort.cuh"
#include "sphcore/params.hpp"
#include "sphcore/solver.hpp"
#include "step.cuh"

namespace sphcore::gpu {

// One iterative solve's state on the device: the source pass's error sum and finished blocks
// (reset by its last block), and the iterations applied this step and since the solver was made.
struct SolveState {
    unsigned long long error_sum;
    unsigned blocks_done;
    int iterations;
    unsigned long long last_error;  // the error sum the last decision saw
    long long iterations_total;
};
// The solves' states that each check gathers into pinned memory with the clock (cuda_solver.cu's
// StepChecks): a solver's solve_states() points to this many.
constexpr int kSolveStates = 2;

template <class Real>
class CudaPressureSolver {
public:
    virtual ~CudaPressureSolver() = default;

    // Whether the step's kernels may be launched with programmatic dependent launch (device.cuh's
    // wait_for_previous_kernel): not where the solver's graph nodes (DFSPH's conditional while
    // nodes) need plain dependencies.
    virtual bool programmatic_launch() const = 0;

    // The step's fixed points. after_density: the sort's and the density pass's results are in s
    // (and the neighbour masks); after_forces: the force pass's (with predicted(), v* and u).
    virtual void after_density(const StepView<Real>& s) = 0;
    virtual void after_forces(const StepView<Real>& s) = 0;

    // Its per-particle memory for n particles (load, when n changes); a new state's warm start
    // (load: none to take up); its bytes, counted with the fluid's state.
    virtual void resize(std::size_t /*n*/) {}
    virtual void clear_warm_start(std::size_t /*n*/, cudaStream_t /*stream*/) {}
    virtual std::size_t memory() const { return 0; }

    // The values the sort carries from id order into cell order for it (none: all null).
    virtual SortCarried<Real> carried() const { return {}; }
    // Where the force pass leaves v* and XSPH's u, cell order, for a solver that integrates the
    // step itself; null (the force pass integrates) otherwise.
    virtual Real4<Real>* predicted_velocity() const { return nullptr; }
    virtual Real4<Real>* predicted_xsph() const { return nullptr; }

    // Its solves' states on the device (kSolveStates of them), which each check reads back; null
    // for a solver without. read_stats: the last step's work from them.
    virtual const SolveState* solve_states() const { return nullptr; }
    virtual void read_stats(const SolveState (&/*states*/)[kSolveStates], std::size_t /*n*/,
                            PressureSolveStats& /*stats*/) const {}

    // The warm starts (Field::DensityWarmStart, Field::DivergenceWarmStart; n values, id order,
    // between steps), for checkpoints: only a solver that keeps them (Solver::set_warm_start).
    virtual void read_warm_start(Field /*f*/, Real* /*out*/, std::size_t /*n*/) const {
        throw std::invalid_argument(Solver::kNoDfsph);
    }
    virtual void set_warm_start(const Real* /*kappa*/, const Real* /*kappa_v*/, std::size_t /*n*/) {
        throw std::invalid_argument(Solver::kNoDfsph);
    }
};

// The scene's pressure solver (the registry: pressure_solvers.cu). stream: the host solver's, on
// which a solver may initialise its memory.
template <class Real>
std::unique_ptr<CudaPressureSolver<Real>> make_cuda_pressure_solver(PressureSolverKind kind, const SimParams<Real>& p,
                                                                   cudaStream_t stream);

}  // namespace sphcore::gpu
