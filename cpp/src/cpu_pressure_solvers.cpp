// The CPU backend's pressure solvers (pressure_solver.hpp), chosen here and nowhere else. A new
// solver: its file (as cpu_dfsph.cpp) with its factory declared in cpu_pressure_solver.hpp, and a
// case below.
#include <stdexcept>

#include "cpu_pressure_solver.hpp"

namespace sphcore {
namespace {

// Weakly compressible SPH: the density pass's equation of state is its pressure and the force pass
// integrates, so it has no passes and no state of its own.
template <class Real>
class CpuWcsph final : public CpuPressureSolver<Real> {
public:
    void resize(std::size_t) override {}
    void gather() override {}
    void after_density() override {}
    void after_forces() override {}
    std::size_t values_per_particle() const override { return 0; }
    void read_warm_start(Field, Real*) const override { throw std::invalid_argument(Solver::kNoDfsph); }
    void set_warm_start(const Real*, const Real*) override { throw std::invalid_argument(Solver::kNoDfsph); }
    PressureSolveStats stats() const override { return {}; }
};

}  // namespace

template <class Real>
std::unique_ptr<CpuPressureSolver<Real>> make_cpu_pressure_solver(PressureSolverKind kind, CpuFluid<Real>& fluid) {
    switch (kind) {
        case PressureSolverKind::Wcsph: return std::make_unique<CpuWcsph<Real>>();
        case PressureSolverKind::Dfsph: return make_cpu_dfsph<Real>(fluid);
    }
    throw std::invalid_argument("pressure solver " + std::to_string(int(kind)) + ": expected one of " +
                                pressure_solver_names());
}

template std::unique_ptr<CpuPressureSolver<float>> make_cpu_pressure_solver(PressureSolverKind, CpuFluid<float>&);
template std::unique_ptr<CpuPressureSolver<double>> make_cpu_pressure_solver(PressureSolverKind, CpuFluid<double>&);

}  // namespace sphcore
