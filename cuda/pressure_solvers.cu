// The registry of the CUDA backend's pressure solvers (pressure_solver.cuh), and the one without
// passes of its own, WCSPH: its pressure is the equation of state's (Mueller et al. 2003's linear
// one, or Tait's: Becker & Teschner 2007), which the density pass evaluates (stages.hpp's
// pressure_of), so its hooks are empty and the step's kernels may all start early.
//
// Adding a pressure solver (IISPH, PBF, ...) to this backend: one file cuda/<name>.cu that defines
// a CudaPressureSolver<Real> (its kernels, its device memory, its passes at the step's fixed points:
// cuda/dfsph.cu is the model) and a factory make_<name>_solver<Real>, explicitly instantiated for
// float and double; here its declaration beside the others and its line in
// make_cuda_pressure_solver. (CMakeLists.txt compiles every cuda/*.cu.)
#include <memory>
#include <stdexcept>
#include <string>

#include "pressure_solver.cuh"

namespace sphcore::gpu {

// The solvers of their own files.
template <class Real>
std::unique_ptr<CudaPressureSolver<Real>> make_dfsph_solver(const SimParams<Real>& p, cudaStream_t stream);  // dfsph.cu

namespace {

template <class Real>
class WcsphSolver final : public CudaPressureSolver<Real> {
public:
    bool programmatic_launch() const override { return true; }
    void after_density(const StepView<Real>&) override {}
    void after_forces(const StepView<Real>&) override {}
};

}  // namespace

template <class Real>
std::unique_ptr<CudaPressureSolver<Real>> make_cuda_pressure_solver(PressureSolverKind kind, const SimParams<Real>& p,
                                                                   cudaStream_t stream) {
    switch (kind) {
        case PressureSolverKind::Wcsph: return std::make_unique<WcsphSolver<Real>>();
        case PressureSolverKind::Dfsph: return make_dfsph_solver<Real>(p, stream);
    }
    throw std::invalid_argument("pressure solver " + std::to_string(int(kind)) + ": expected one of " +
                                pressure_solver_names());
}

template std::unique_ptr<CudaPressureSolver<float>> make_cuda_pressure_solver(PressureSolverKind, const SimParams<float>&,
                                                                               cudaStream_t);
template std::unique_ptr<CudaPressureSolver<double>> make_cuda_pressure_solver(PressureSolverKind, const SimParams<double>&,
                                                                                cudaStream_t);

}  // namespace sphcore::gpu
