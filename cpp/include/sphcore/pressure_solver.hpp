// The pressure solvers: the one place that names them. A scene picks one (scene field
// pressure_solver); each backend runs it as a strategy (cpp/src/cpu_pressure_solver.hpp,
// cuda/pressure_solver.cuh), called at fixed points of the step (step_passes.hpp). The shared
// passes never ask which solver runs: they read what the solver asks of them (PressureSolverPasses),
// copied into SimParams once, at construction.
//
// Adding a solver: an enumerator and a row of kPressureSolvers here, its per-particle terms in
// their own header (as dfsph.hpp), and one file per backend (as cpp/src/cpu_dfsph.cpp and
// cuda/dfsph.cu) registered in that backend's factory.
#pragma once

#include <stdexcept>
#include <string>

namespace sphcore {

enum class PressureSolverKind : int {
    // Weakly compressible SPH: the pressure from the equation of state (stages.hpp: pressure_of),
    // the force pass integrates; no passes of its own.
    Wcsph = 0,
    // Divergence-free SPH (Bender & Koschier 2015, 2017; dfsph.hpp): the pressures solved for.
    Dfsph = 1,
};

// What a solver asks of the step's shared passes.
struct PressureSolverPasses {
    // The solver finds the pressure itself: the density pass sets no pressure from the equation of
    // state (0 until the solver's; and there is no speed of sound in the CFL limit), and the force
    // pass predicts instead of integrating, writing v* = v + dt a_nonpressure and XSPH's u for the
    // solver, whose last pass integrates (the new state, the step's maxima). False: the equation
    // of state's pressure, and the force pass integrates. (One flag, not two, while every solver
    // that finds its pressure also integrates: the kernels read one byte of their parameters.)
    bool solves_pressure;
};

struct PressureSolverInfo {
    PressureSolverKind kind;
    const char* name;  // the scene's value
    PressureSolverPasses passes;
};

inline constexpr PressureSolverInfo kPressureSolvers[] = {
    {PressureSolverKind::Wcsph, "wcsph", {false}},
    {PressureSolverKind::Dfsph, "dfsph", {true}},
};

inline const PressureSolverInfo& pressure_solver_info(PressureSolverKind kind) {
    for (const PressureSolverInfo& s : kPressureSolvers)
        if (s.kind == kind) return s;
    return kPressureSolvers[0];  // unreachable: every enumerator has its row
}

// The names, for errors: "'wcsph', 'dfsph'".
inline std::string pressure_solver_names() {
    std::string names;
    for (const PressureSolverInfo& s : kPressureSolvers) names += (names.empty() ? "'" : ", '") + std::string(s.name) + "'";
    return names;
}

// The solver of a scene value; throws std::invalid_argument naming the field and the allowed values.
inline PressureSolverKind pressure_solver_of(const std::string& name) {
    for (const PressureSolverInfo& s : kPressureSolvers)
        if (name == s.name) return s.kind;
    throw std::invalid_argument("field 'pressure_solver' = '" + name + "': expected one of " + pressure_solver_names());
}

}  // namespace sphcore
