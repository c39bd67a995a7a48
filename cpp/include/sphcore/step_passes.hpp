// The order of a step's passes, written once for both backends. Each backend's step type supplies
// the passes (the CPU runs them, CUDA enqueues them into the step's graph); the pressure solver
// (pressure_solver.hpp) is called at its two fixed points.
//
//   1. sort by grid column and density (the equation of state's pressure, if the solver has one)
//   2. the pressure solver, after the density (DFSPH: its factors and the divergence solve)
//   3. surface normals, if an effect needs them (surface tension, foam)
//   4. forces, and the integration, or the prediction the solver takes up
//   5. the pressure solver, after the forces (DFSPH: the density solve and the drift)
//   6. foam, on the step's start state, if the scene has it
#pragma once

namespace sphcore {

template <class Step>
void run_step_passes(Step& s) {
    s.sort_and_density();
    s.pressure_solver_after_density();
    if (s.has_normals()) s.surface_normals();
    s.forces();
    s.pressure_solver_after_forces();
    if (s.has_foam()) s.foam();
}

}  // namespace sphcore
